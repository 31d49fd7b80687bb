"""Batched 2-D simulator: B differential-drive robots with IR sensors in one world.

The layout follows gymnax: `SimParams` (world geometry and robot/sensor settings, fixed), `SimState`
(arrays of shape (B, ...)), and a step function over them; `Simulator` bundles the three with a
seeded noise generator for everyday use (a Gymnasium-like `reset` / `step`).

The world's obstacles (`rcnav.env.obstacles`) are walls to the rays and bodies. Each robot has its
own copy of the moving ones (`SimState.obstacles`, (B, K, 4)), moved on at every step before the
robot: a robot's run then depends on its own time alone, not on when the others in its batch
started, and `Simulator.reset_obstacles` can restart one robot's world. Obstacles ignore the
robots, so the copies of robots reset together stay alike, and with `robots_are_obstacles` (the
robots see and hit each other) every robot shares one obstacle world.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numba as nb
import numpy as np

from rcnav.env.geometry import (
    closest_on_segment,
    locate_point,
    min_distance_to_segments,
    ray_distance,
    ray_shape,
    segments_within,
    shape_depth,
)
from rcnav.env.obstacles import advance_obstacles, obstacle_clearance
from rcnav.env.robot import RobotParams, SensorParams
from rcnav.env.world import World
from rcnav.errors import ConfigError

_PUSH_ITERS = 4
_NOISE_BLOCK = 256
# what the plain kernels pass for no obstacles and no faults (compile-time constants)
_NO_SPEC = np.zeros((0, 7))
_NO_WAYPOINTS = np.zeros((0, 2))
_NO_FAULTS = np.zeros((0, 2))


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


@nb.njit(cache=True, nogil=True)
def _resolve_contacts(
    x: float,
    y: float,
    segs: np.ndarray,
    radius: float,
    obs: np.ndarray,
    spec: np.ndarray,
    pose: np.ndarray,
    me: int,
    robots: bool,
) -> tuple[float, float, bool, bool]:
    """Push a disc at (x, y) out of every segment, obstacle at obs (K, 4) and (with `robots`)
    other robot at pose (B, 3) but `me`; returns new x, y, touched, still penetrating."""
    touched = False
    others = pose.shape[0] if robots else 0
    for _ in range(_PUSH_ITERS):
        moved = False
        for s in range(segs.shape[0]):
            cx, cy = closest_on_segment(x, y, segs[s])
            dx, dy = x - cx, y - cy
            d = math.hypot(dx, dy)
            if d < radius:
                touched = True
                if d > 1e-12:
                    k = (radius - d) / d * (1.0 + 1e-9)
                    x += dx * k
                    y += dy * k
                    moved = True
        for k in range(spec.shape[0] + others):
            depth, nx, ny = _body_depth(x, y, radius, obs, spec, pose, k, me)
            if depth > 0.0:
                touched = True
                x += nx * depth * (1.0 + 1e-9)
                y += ny * depth * (1.0 + 1e-9)
                moved = True
        if not moved:
            break
    bad = False
    if not touched:
        return x, y, touched, bad
    for s in range(segs.shape[0]):
        cx, cy = closest_on_segment(x, y, segs[s])
        if math.hypot(x - cx, y - cy) < radius - 1e-10:
            bad = True
    for k in range(spec.shape[0] + others):
        if _body_depth(x, y, radius, obs, spec, pose, k, me)[0] > 1e-10:
            bad = True
    return x, y, touched, bad


@nb.njit(cache=True, nogil=True)
def _body_depth(
    x: float,
    y: float,
    radius: float,
    obs: np.ndarray,
    spec: np.ndarray,
    pose: np.ndarray,
    k: int,
    me: int,
) -> tuple[float, float, float]:
    """Penetration of a robot at (x, y) into obstacle k < K, or robot k - K (none into itself)."""
    n = spec.shape[0]
    if k < n:
        if abs(x - obs[k, 0]) >= radius + spec[k, 1] or abs(y - obs[k, 1]) >= radius + spec[k, 2]:
            return -1.0, 0.0, 0.0
        return shape_depth(
            0, x, y, radius, radius, int(spec[k, 0]), obs[k, 0], obs[k, 1], spec[k, 1], spec[k, 2]
        )
    if (
        k - n == me
        or abs(x - pose[k - n, 0]) >= 2 * radius
        or abs(y - pose[k - n, 1]) >= 2 * radius
    ):
        return -1.0, 0.0, 0.0
    return shape_depth(0, x, y, radius, radius, 0, pose[k - n, 0], pose[k - n, 1], radius, radius)


@nb.njit(cache=True, nogil=True)
def _read_sensors(
    x: float,
    y: float,
    th: float,
    segs: np.ndarray,
    ray_angles: np.ndarray,
    table: np.ndarray,
    radius: float,
    max_range: float,
    noise: np.ndarray,
    use_noise: bool,
    out: np.ndarray,
    obs: np.ndarray,
    spec: np.ndarray,
    pose: np.ndarray,
    me: int,
    robots: bool,
    faults: np.ndarray,
    idx: np.ndarray,
    near: np.ndarray,
) -> None:
    """Normalised readings of one robot's sensors into out (n_sensors,): walls, obstacles at obs
    (K, 4), other robots at pose (B, 3) with `robots`; then each sensor's fault (n_sensors, 2).
    idx (S,) and near (K + B, 4) are scratch space."""
    n_s, n_r = ray_angles.shape
    n_t = table.shape[0]
    reach = radius + max_range
    n_near = segments_within(x, y, segs, reach, idx)
    n_obs = spec.shape[0]
    n_any = n_obs + (pose.shape[0] if robots else 0)
    m = 0
    for k in range(n_any):
        if k < n_obs:
            ox, oy, ext = obs[k, 0], obs[k, 1], math.sqrt(spec[k, 1] ** 2 + spec[k, 2] ** 2)
        else:
            ox, oy, ext = pose[k - n_obs, 0], pose[k - n_obs, 1], radius
        d = math.sqrt((ox - x) ** 2 + (oy - y) ** 2)
        if k - n_obs != me and d < reach + ext:
            # its index, and the cone of directions (unit vector, cosine of the half angle) that
            # can meet the circle of radius ext around it
            near[m, 0] = k
            near[m, 1], near[m, 2] = (ox - x) / max(d, 1e-300), (oy - y) / max(d, 1e-300)
            near[m, 3] = math.sqrt(1.0 - (ext / d) ** 2) if d > ext else -2.0
            m += 1
    for i in range(n_s):
        acc = 0.0
        sd = 0.0
        for j in range(n_r):
            a = th + ray_angles[i, j]
            ca, sa = math.cos(a), math.sin(a)
            t = ray_distance(x, y, ca, sa, segs, idx, n_near, reach)
            if m > 0:
                t = min(t, _ray_bodies(x, y, ca, sa, obs, spec, pose, radius, near, m))
            t -= radius
            t = max(0.0, min(t, max_range))
            k = 0
            while k < n_t - 2 and table[k + 1, 0] < t:
                k += 1
            d0, d1 = table[k, 0], table[k + 1, 0]
            w = min(1.0, max(0.0, (t - d0) / (d1 - d0)))
            v = table[k, 1] + w * (table[k + 1, 1] - table[k, 1])
            acc += v
            sd += v * (table[k, 2] + w * (table[k + 1, 2] - table[k, 2]))
        v = acc / n_r
        if use_noise:
            v += sd / n_r * noise[i]
        out[i] = min(1.0, max(0.0, v))
    for i in range(faults.shape[0]):
        fault = faults[i, 0]
        if fault == 1.0:
            out[i] = 0.0
        elif fault == 2.0:
            out[i] = faults[i, 1]
        elif fault == 3.0:
            out[i] = min(1.0, max(0.0, out[i] + faults[i, 1]))


@nb.njit(cache=True, nogil=True)
def _ray_bodies(
    x: float,
    y: float,
    dx: float,
    dy: float,
    obs: np.ndarray,
    spec: np.ndarray,
    pose: np.ndarray,
    radius: float,
    near: np.ndarray,
    m: int,
) -> float:
    """Distance along the unit ray to the nearest of the obstacles and robots near[:m] (rows
    [k, cone]: k < K obstacle k at obs (K, 4), else robot k - K at pose (B, 3)), each tried only
    if the ray is in its cone; inf on a miss."""
    n_obs = spec.shape[0]
    t = np.inf
    for q in range(m):
        if dx * near[q, 1] + dy * near[q, 2] < near[q, 3] - 1e-9:
            continue
        k = int(near[q, 0])
        if k < n_obs:
            kind, ox, oy, hx, hy = int(spec[k, 0]), obs[k, 0], obs[k, 1], spec[k, 1], spec[k, 2]
        else:
            kind, ox, oy, hx, hy = 0, pose[k - n_obs, 0], pose[k - n_obs, 1], radius, radius
        t = min(t, ray_shape(x, y, dx, dy, kind, ox, oy, hx, hy))
    return t


@nb.njit(cache=True, nogil=True)
def _step_kernel(
    pose,
    room,
    prev_room,
    collisions,
    in_contact,
    commands,
    segs,
    verts,
    offsets,
    room_ids,
    ray_angles,
    table,
    radius,
    axle,
    cm_per_step,
    max_speed,
    dt,
    max_range,
    noise,
    use_noise,
    readings,
    obs,
    waypoint,
    spec,
    waypoints,
    robots,
    faults,
):
    """Advance every robot (its obstacles first) one control step in place, then read the
    sensors of all."""
    for b in range(pose.shape[0]):
        if spec.shape[0] > 0:
            advance_obstacles(obs[b], waypoint[b], spec, waypoints, segs, dt)
        x, y, th = pose[b, 0], pose[b, 1], pose[b, 2]
        vl = min(max_speed, max(-max_speed, commands[b, 0])) * cm_per_step
        vr = min(max_speed, max(-max_speed, commands[b, 1])) * cm_per_step
        v = 0.5 * (vl + vr)
        w = (vr - vl) / axle
        if abs(w) * dt > 1e-9:
            nth = th + w * dt
            nx = x + v / w * (math.sin(nth) - math.sin(th))
            ny = y - v / w * (math.cos(nth) - math.cos(th))
        else:
            nth = th + w * dt
            nx = x + v * dt * math.cos(th + 0.5 * w * dt)
            ny = y + v * dt * math.sin(th + 0.5 * w * dt)
        nx, ny, touched, bad = _resolve_contacts(
            nx, ny, segs, radius, obs[b], spec, pose, b, robots
        )
        if bad:
            nx, ny = x, y
            touched = True
        nth = math.atan2(math.sin(nth), math.cos(nth))
        pose[b, 0], pose[b, 1], pose[b, 2] = nx, ny, nth
        if touched and not in_contact[b]:
            collisions[b] += 1
        in_contact[b] = touched
        r = locate_point(nx, ny, verts, offsets)
        if r >= 0:
            rid = room_ids[r]
            if rid != room[b]:
                if room[b] > 0:
                    prev_room[b] = room[b]
                room[b] = rid
    _read_kernel(
        pose,
        segs,
        ray_angles,
        table,
        radius,
        max_range,
        noise,
        use_noise,
        readings,
        obs,
        spec,
        robots,
        faults,
    )


@nb.njit(cache=True, nogil=True)
def _read_kernel(
    pose,
    segs,
    ray_angles,
    table,
    radius,
    max_range,
    noise,
    use_noise,
    readings,
    obs,
    spec,
    robots,
    faults,
):
    """Sensor readings of every robot without moving, (B, n_sensors) in place."""
    idx = np.empty(segs.shape[0], dtype=np.int64)
    near = np.empty((spec.shape[0] + pose.shape[0], 4))
    for b in range(pose.shape[0]):
        _read_sensors(
            pose[b, 0],
            pose[b, 1],
            pose[b, 2],
            segs,
            ray_angles,
            table,
            radius,
            max_range,
            noise[b],
            use_noise,
            readings[b],
            obs[b],
            spec,
            pose,
            b,
            robots,
            faults,
            idx,
            near,
        )


@nb.njit(cache=True, nogil=True)
def _step_plain(
    pose,
    room,
    prev_room,
    collisions,
    in_contact,
    commands,
    segs,
    verts,
    offsets,
    room_ids,
    ray_angles,
    table,
    radius,
    axle,
    cm_per_step,
    max_speed,
    dt,
    max_range,
    noise,
    use_noise,
    readings,
):
    """`_step_kernel` with no obstacles, no faults and the robots alone (fewer arguments to
    pass)."""
    _step_kernel(
        pose,
        room,
        prev_room,
        collisions,
        in_contact,
        commands,
        segs,
        verts,
        offsets,
        room_ids,
        ray_angles,
        table,
        radius,
        axle,
        cm_per_step,
        max_speed,
        dt,
        max_range,
        noise,
        use_noise,
        readings,
        np.empty((pose.shape[0], 0, 4)),
        np.empty((pose.shape[0], 0), dtype=np.int64),
        _NO_SPEC,
        _NO_WAYPOINTS,
        False,
        _NO_FAULTS,
    )


def step_inplace(
    params: SimParams, state: SimState, commands: np.ndarray, noise: np.ndarray, out: np.ndarray
) -> np.ndarray:
    """Advance `state` one step under wheel commands (B, 2) in steps/s; readings into out (B, 8).

    `noise` holds standard normals (B, n_sensors) for the sensor noise (ignored when it is off).
    """
    r, s = params.robot, params.sensors
    if params.plain:
        _step_plain(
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
    _step_kernel(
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
    _read_kernel(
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
