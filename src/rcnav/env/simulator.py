"""Batched 2-D simulator: B differential-drive robots with IR sensors in one world.

The layout follows gymnax: `SimParams` (world geometry and robot/sensor settings, fixed), `SimState`
(arrays of shape (B, ...)), and a step function over them; `Simulator` bundles the three with a
seeded noise generator for everyday use (a Gymnasium-like `reset` / `step`). The compiled
kernels are in `rcnav.env.sim_kernels`.

The world's obstacles (`rcnav.env.obstacles`) are walls to the rays and bodies. Each robot has its
own copy of the moving ones (`SimState.obstacles`, (B, K, 4)), moved on at every step before the
robot: a robot's run then depends on its own time alone, not on when the others in its batch
started, and `Simulator.reset_obstacles` can restart one robot's world. Obstacles ignore the
robots, so the copies of robots reset together stay alike, and with `robots_are_obstacles` (the
robots see and hit each other) every robot shares one obstacle world.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from rcnav.env.geometry import min_distance_to_segments
from rcnav.env.obstacles import obstacle_clearance
from rcnav.env.robot import RobotParams, SensorParams
from rcnav.env.sim_kernels import read_kernel, step_kernel, step_plain
from rcnav.env.world import World
from rcnav.errors import ConfigError

_NOISE_BLOCK = 256


@dataclass(frozen=True, eq=False)
class SimParams:
    """Everything fixed during a simulation: world geometry and obstacles, robot body, sensors."""

    world: World
    robot: RobotParams = field(default_factory=RobotParams)
    sensors: SensorParams = field(default_factory=SensorParams)
    robots_are_obstacles: bool = False
    """Whether the robots see and hit each other, as moving discs (collisions counted as with the
    walls); otherwise each robot is alone in its world."""

    def __post_init__(self) -> None:
        segs = self.world.segments
        verts, offsets = self.world.polygon_arrays
        spec, waypoints, init = self.world.obstacle_arrays
        object.__setattr__(self, "segments", segs)
        object.__setattr__(self, "verts", verts)
        object.__setattr__(self, "offsets", offsets)
        object.__setattr__(self, "ray_angles", self.sensors.ray_angles())
        object.__setattr__(self, "table", self.sensors.table_array())
        object.__setattr__(self, "faults", self.sensors.fault_array())
        object.__setattr__(self, "obstacle_spec", spec)
        object.__setattr__(self, "waypoints", waypoints)
        object.__setattr__(self, "obstacle_start", init)
        # nothing but walls and the sensors as they are: the kernels' shorter call
        plain = not (len(spec) or self.robots_are_obstacles or self.sensors.faulty)
        object.__setattr__(self, "plain", plain)

    @property
    def n_obstacles(self) -> int:
        """Number of obstacles K."""
        return self.obstacle_spec.shape[0]

    def start_obstacles(self, n_robots: int) -> tuple[np.ndarray, np.ndarray]:
        """The obstacles at the start, (B, K, 4) [x, y, vx, vy], and next waypoints (B, K)."""
        obs = np.ascontiguousarray(np.repeat(self.obstacle_start[None], n_robots, axis=0))
        return obs, np.zeros((n_robots, self.n_obstacles), dtype=np.int64)


@dataclass
class SimState:
    """Per-robot state, batch-first: pose (B, 3) [x cm, y cm, heading rad], rooms, contacts, and
    each robot's copy of the obstacles, (B, K, 4) [x, y, vx, vy] and next waypoints (B, K) (None:
    at their start, filled in at the first step)."""

    pose: np.ndarray
    room: np.ndarray
    prev_room: np.ndarray
    collisions: np.ndarray
    in_contact: np.ndarray
    obstacles: np.ndarray | None = None
    waypoint: np.ndarray | None = None

    @property
    def n_robots(self) -> int:
        """Batch size B."""
        return self.pose.shape[0]

    def copy(self) -> SimState:
        """A deep copy."""
        return SimState(
            *(
                None if getattr(self, f) is None else np.array(getattr(self, f))
                for f in self.__dataclass_fields__
            )
        )


def step_inplace(
    params: SimParams, state: SimState, commands: np.ndarray, noise: np.ndarray, out: np.ndarray
) -> np.ndarray:
    """Advance `state` one step under wheel commands (B, 2) in steps/s; readings into out (B, 8).

    `noise` holds standard normals (B, n_sensors) for the sensor noise (ignored when it is off).
    """
    r, s = params.robot, params.sensors
    if params.plain:
        step_plain(
            state.pose,
            state.room,
            state.prev_room,
            state.collisions,
            state.in_contact,
            commands,
            params.segments,
            params.verts,
            params.offsets,
            params.world.room_ids,
            params.ray_angles,
            params.table,
            r.radius,
            r.axle,
            r.cm_per_step,
            r.max_speed,
            r.dt,
            s.max_range,
            noise,
            s.noise,
            out,
        )
        return out
    if state.obstacles is None or state.waypoint is None:
        state.obstacles, state.waypoint = params.start_obstacles(state.n_robots)
    step_kernel(
        state.pose,
        state.room,
        state.prev_room,
        state.collisions,
        state.in_contact,
        commands,
        params.segments,
        params.verts,
        params.offsets,
        params.world.room_ids,
        params.ray_angles,
        params.table,
        r.radius,
        r.axle,
        r.cm_per_step,
        r.max_speed,
        r.dt,
        s.max_range,
        noise,
        s.noise,
        out,
        state.obstacles,
        state.waypoint,
        params.obstacle_spec,
        params.waypoints,
        params.robots_are_obstacles,
        params.faults,
    )
    return out


def step(
    params: SimParams, state: SimState, commands: np.ndarray, noise: np.ndarray
) -> tuple[SimState, np.ndarray]:
    """Pure step: a new state and the readings (B, n_sensors); `state` is left untouched."""
    new = state.copy()
    out = np.empty((state.n_robots, params.sensors.n_sensors))
    step_inplace(params, new, _as_commands(commands, state.n_robots), noise, out)
    return new, out


def read_sensors(
    params: SimParams,
    pose: np.ndarray,
    noise: np.ndarray | None = None,
    obstacles: np.ndarray | None = None,
) -> np.ndarray:
    """Readings at poses (B, 3) -> (B, n_sensors) among obstacles (B, K, 4) (None: at their
    start); noise-free when `noise` is None."""
    pose = np.ascontiguousarray(pose, dtype=np.float64).reshape(-1, 3)
    out = np.empty((pose.shape[0], params.sensors.n_sensors))
    use = noise is not None and params.sensors.noise
    nz = np.zeros_like(out) if noise is None else np.ascontiguousarray(noise, dtype=np.float64)
    if obstacles is None:
        obstacles = params.start_obstacles(pose.shape[0])[0]
    read_kernel(
        pose,
        params.segments,
        params.ray_angles,
        params.table,
        params.robot.radius,
        params.sensors.max_range,
        nz,
        use,
        out,
        np.ascontiguousarray(obstacles, dtype=np.float64),
        params.obstacle_spec,
        params.robots_are_obstacles,
        params.faults,
    )
    return out


def initial_state(params: SimParams, pose: np.ndarray) -> SimState:
    """State at poses (B, 3): current room from geometry, previous room undefined (0)."""
    pose = np.array(pose, dtype=np.float64).reshape(-1, 3)
    clearance = min_distance_to_segments(np.ascontiguousarray(pose[:, :2]), params.segments)
    if np.any(clearance < params.robot.radius):
        b = int(np.argmin(clearance))
        raise ConfigError(
            f"pose[{b}] = {pose[b].tolist()}: the body overlaps a wall ({clearance[b]:.2f} cm from "
            f"its centre, radius {params.robot.radius:g})"
        )
    room = params.world.locate(pose[:, :2]).astype(np.int64)
    if np.any(room == 0):
        raise ConfigError(f"pose[{int(np.argmin(room))}]: not inside any room")
    B = pose.shape[0]
    obstacles, waypoint = params.start_obstacles(B)
    _check_clear(params, pose)
    return SimState(
        pose=pose,
        room=room,
        prev_room=np.zeros(B, dtype=np.int64),
        collisions=np.zeros(B, dtype=np.int64),
        in_contact=np.zeros(B, dtype=np.bool_),
        obstacles=obstacles,
        waypoint=waypoint,
    )


def _check_clear(params: SimParams, pose: np.ndarray) -> None:
    """ConfigError if a body at poses (B, 3) overlaps an obstacle at its start or (with
    `robots_are_obstacles`) another of the robots."""
    radius = params.robot.radius
    if params.n_obstacles:
        gap = obstacle_clearance(
            np.ascontiguousarray(pose[:, :2]), params.obstacle_spec, params.obstacle_start
        )
        if np.any(gap < radius):
            b = int(np.argmin(gap))
            raise ConfigError(
                f"pose[{b}] = {pose[b].tolist()}: the body overlaps an obstacle ({gap[b]:.2f} cm "
                f"from its centre, radius {radius:g})"
            )
    if params.robots_are_obstacles and len(pose) > 1:
        d = np.hypot(*(pose[:, None, :2] - pose[None, :, :2]).transpose(2, 0, 1))
        d[np.diag_indices(len(pose))] = np.inf
        if d.min() < 2 * radius:
            a, b = np.unravel_index(int(np.argmin(d)), d.shape)
            raise ConfigError(
                f"pose[{a}] and pose[{b}]: the robots overlap ({d[a, b]:.2f} cm apart)"
            )


def sample_poses(
    params: SimParams, rooms: np.ndarray, rng: np.random.Generator, margin: float = 3.0
) -> np.ndarray:
    """Uniform random poses (B, 3) inside room ids (B,), at least `margin` cm off the walls and the
    obstacles at their start (with `robots_are_obstacles`, off each other too)."""
    world = params.world
    rooms = np.asarray(rooms, dtype=np.int64).reshape(-1)
    out = np.empty((rooms.size, 3))
    need = params.robot.radius + margin
    for b, rid in enumerate(rooms):
        poly = world.room(int(rid)).polygon
        lo, hi = poly.min(0), poly.max(0)
        for _ in range(10_000):
            p = rng.uniform(lo, hi, size=(64, 2))
            ok = (world.locate(p) == rid) & (min_distance_to_segments(p, params.segments) > need)
            if params.n_obstacles:
                start = params.obstacle_start
                ok &= obstacle_clearance(p, params.obstacle_spec, start) > need
            if params.robots_are_obstacles and b > 0:
                gap = np.hypot(*(p[:, None] - out[None, :b, :2]).transpose(2, 0, 1)).min(1)
                ok &= gap > need + params.robot.radius
            if ok.any():
                out[b, :2] = p[np.argmax(ok)]
                break
        else:
            raise ConfigError(f"room {rid}: no free pose {need:g} cm from the walls")
        out[b, 2] = rng.uniform(-np.pi, np.pi)
    return out


def _as_commands(commands: np.ndarray, n_robots: int) -> np.ndarray:
    c = np.ascontiguousarray(commands, dtype=np.float64)
    if c.shape != (n_robots, 2):
        raise ConfigError(f"commands: expected shape ({n_robots}, 2), got {c.shape}")
    return c


class Simulator:
    """B robots in one world with seeded sensor noise; `reset` and `step` return readings (B, 8)."""

    def __init__(
        self,
        world: World,
        n_robots: int = 1,
        robot: RobotParams | None = None,
        sensors: SensorParams | None = None,
        seed: int | np.random.SeedSequence = 0,
        robots_are_obstacles: bool = False,
    ):
        if not (isinstance(n_robots, int | np.integer) and n_robots >= 1):
            raise ConfigError(f"n_robots: must be a positive integer, got {n_robots!r}")
        self.params = SimParams(
            world, robot or RobotParams(), sensors or SensorParams(), robots_are_obstacles
        )
        self.n_robots = int(n_robots)
        ss = seed if isinstance(seed, np.random.SeedSequence) else np.random.SeedSequence(seed)
        pose_ss, noise_ss = ss.spawn(2)
        self.pose_rng = np.random.default_rng(pose_ss)
        self.noise_rng = np.random.default_rng(noise_ss)
        self._noise = np.empty((0,))
        self._noise_pos = _NOISE_BLOCK
        self._readings = np.empty((self.n_robots, self.params.sensors.n_sensors))
        self.state: SimState | None = None

    @property
    def world(self) -> World:
        """The world."""
        return self.params.world

    def _next_noise(self) -> np.ndarray:
        if self._noise_pos >= _NOISE_BLOCK:
            n_s = self.params.sensors.n_sensors
            self._noise = self.noise_rng.standard_normal((_NOISE_BLOCK, self.n_robots, n_s))
            self._noise_pos = 0
        z = self._noise[self._noise_pos]
        self._noise_pos += 1
        return z

    def reset(self, pose: np.ndarray | None = None, rooms: np.ndarray | None = None) -> np.ndarray:
        """Place the robots at `pose` (B, 3), or at random poses in `rooms` (B,) or goal rooms."""
        if pose is None:
            if rooms is None:
                rooms = self.pose_rng.choice(self.world.goal_rooms, size=self.n_robots)
            pose = sample_poses(self.params, rooms, self.pose_rng)
        pose = np.asarray(pose, dtype=np.float64)
        if pose.shape != (self.n_robots, 3):
            raise ConfigError(f"pose: expected shape ({self.n_robots}, 3), got {pose.shape}")
        self.state = initial_state(self.params, pose)
        return self.observe()

    def observe(self) -> np.ndarray:
        """Fresh (noisy) readings at the current poses, (B, 8); draws noise."""
        state = self._state()
        return read_sensors(self.params, state.pose, self._next_noise(), state.obstacles)

    def reset_obstacles(self, index: np.ndarray | None = None) -> None:
        """Put robots `index`' (K,) copies of the obstacles (default all) back at their start."""
        state = self._state()
        idx = slice(None) if index is None else np.asarray(index, dtype=np.int64).reshape(-1)
        start, _ = self.params.start_obstacles(1)
        if state.obstacles is None or state.waypoint is None:
            state.obstacles, state.waypoint = self.params.start_obstacles(self.n_robots)
        state.obstacles[idx] = start[0]
        state.waypoint[idx] = 0

    def _state(self) -> SimState:
        if self.state is None:
            raise RuntimeError("call reset() before step()")
        return self.state

    def step(self, commands: np.ndarray) -> np.ndarray:
        """Apply wheel commands (B, 2) in steps/s (clipped to the limit) for one 32 ms step."""
        state = self._state()
        c = commands
        if not (
            isinstance(c, np.ndarray)
            and c.dtype == np.float64
            and c.flags.c_contiguous
            and c.shape == (self.n_robots, 2)
        ):
            c = _as_commands(commands, self.n_robots)
        if not np.isfinite(c).all():
            raise ConfigError("commands: wheel speeds must be finite (got NaN or inf)")
        step_inplace(self.params, state, c, self._next_noise(), self._readings)
        return self._readings.copy()

    def teleport(self, index: np.ndarray, pose: np.ndarray, fresh: bool = False) -> None:
        """Move robots `index` (K,) to poses (K, 3); labels follow the geometry.

        Kidnapping keeps the room it came from as the previous room; `fresh` (a restart) leaves
        the previous room undefined, as at `reset`. The obstacles stay where they are (checked
        only at their start; `reset_obstacles` puts them back).
        """
        state = self._state()
        index = np.asarray(index, dtype=np.int64).reshape(-1)
        moved = initial_state(self.params, np.asarray(pose).reshape(-1, 3))
        for k, b in enumerate(index):
            new_room = moved.room[k]
            if fresh:
                state.room[b], state.prev_room[b] = new_room, moved.prev_room[k]
            elif new_room != state.room[b]:
                state.prev_room[b] = state.room[b]
                state.room[b] = new_room
            state.pose[b] = moved.pose[k]
            state.in_contact[b] = False


__all__ = [
    "SimParams",
    "SimState",
    "Simulator",
    "initial_state",
    "read_sensors",
    "sample_poses",
    "step",
    "step_inplace",
]
