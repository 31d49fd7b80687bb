"""The teacher: a door-graph route planner steering a Braitenberg obstacle avoidance, batched.

Route: the next room comes from `World.next_room[current, goal]` (shortest paths on the door graph,
ties broken by the smallest room id), so the same junction and goal always give the same decision.
Steering: inside the current room the robot follows the descent direction of a geodesic distance
field towards a point just beyond the next doorway (fields are computed once per world on a grid,
costlier near walls), blended with a linear Braitenberg avoidance on the 8 IR readings. In the goal
room it drives towards random interior points (the next one whenever it reaches one). Its goals
come from outside (`reset`, `set_goal`): the navigation task (`rcnav.env.task`) gives them, as it
does the controller's; `goal_set`, `goal_dwell_steps` and `max_segment_steps` are the rules of
the task under which the supervisor's demonstrations are recorded (`task_rules`). The fields are
built in `rcnav.teacher.fields` (`build_fields`, `SteeringFields`, re-exported here).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import ClassVar

import numba
import numpy as np

from rcnav.configio import Range, check_ranges
from rcnav.env.simulator import SimParams, SimState
from rcnav.env.task import GOAL_SETS, TaskRules
from rcnav.errors import ConfigError
from rcnav.teacher.fields import SteeringFields, _direction, build_fields


@dataclass(frozen=True)
class SupervisorConfig:
    """Supervisor settings (speeds in steps/s, lengths in cm)."""

    speed: float = 220.0
    """Cruise speed (steps/s) when facing the route."""
    turn_gain: float = 160.0
    """Turn command per radian of heading error."""
    turn_back_angle: float = 2.6
    """A route more than this far behind (rad) is turned towards on the left; pi: the shorter
    way, whose sign flips near pi, which an imitating network cannot see (docs/decisions.md)."""
    avoid_gain: float = 400.0
    """Gain of the Braitenberg avoidance term on the IR readings."""
    front_slowdown: float = 0.6
    """Fraction of the speed taken off at the largest front reading."""
    smoothing: float = 0.6
    """Exponential smoothing of the commands from one step to the next."""
    grid: float = 2.0
    """Cell size (cm) of the geodesic steering fields."""
    wall_margin: float = 10.0
    """Clearance (cm) beyond the robot's radius within which cells near walls cost more."""
    wall_cost: float = 12.0
    """Extra cost of a cell at a wall in the steering fields."""
    door_depth: float = 18.0
    """How far (cm) past a doorway the route's target point lies."""
    interior_clearance: float = 15.0
    """Least wall distance (cm) of the random interior points of a goal room."""
    interior_points: int = 12
    """Random interior points drawn per room."""
    goal_set: str = "goal"
    """Rooms the recording's next goal is drawn from: goal (the world's goal rooms) or all."""
    arrive_radius: float = 8.0
    """Distance (cm) at which an interior point counts as reached."""
    goal_dwell_steps: int = 150
    """Steps in a goal room before the recording's next goal (the evaluation's dwell, so that the
    data hold its turn back at a doorway just entered); 0: on entering it."""
    max_segment_steps: int = 6000
    """Steps after which a recording's route segment is given up and a new goal drawn."""
    kidnap_share: float = 0.0
    """Share of the recording's route segments in which the robot is moved to a random pose in
    another room partway (kidnapped; the goal stays), so that a localization readout trained on
    the recording learns to let go of the room it was in; 0: none."""
    kidnap_delay: int = 30
    """Earliest step of a segment at which its kidnap comes."""
    kidnap_spread: int = 1500
    """The kidnap comes a uniform draw of 0 to this many steps after `kidnap_delay`."""
    noise_start_prob: float = 0.003
    """Probability per step that a perturbation burst starts."""
    noise_min_len: int = 15
    """Shortest perturbation burst (steps)."""
    noise_max_len: int = 60
    """Longest perturbation burst (steps)."""
    noise_turn: float = 150.0
    """Scale of a burst's random turn offset (steps/s)."""
    noise_speed: float = 80.0
    """Scale of a burst's random speed offset (steps/s)."""

    #: each numeric field's allowed values, checked when a configuration is made
    RANGES: ClassVar[dict[str, Range]] = {
        "speed": (0, 1000, False),
        "turn_gain": (0, 1e4),
        "turn_back_angle": (0, math.pi, False),
        "avoid_gain": (0, 1e5),
        "front_slowdown": (0, 1),
        "smoothing": (0, 0.999),
        "grid": (0.5, 50),
        "wall_margin": (0, 100, False),
        "wall_cost": (0, 1e4),
        "door_depth": (0, 200, False),
        "interior_clearance": (0, 200, False),
        "interior_points": (1, 1000),
        "arrive_radius": (0, 200, False),
        "goal_dwell_steps": (0, 2**62),
        "max_segment_steps": (1, 2**62),
        "kidnap_share": (0, 1),
        "kidnap_delay": (1, 2**31),
        "kidnap_spread": (0, 2**31),
        "noise_start_prob": (0, 0.999),
        "noise_min_len": (1, 100_000),
        "noise_max_len": (1, 100_000),
        "noise_turn": (0, 1e4),
        "noise_speed": (0, 1e4),
    }

    def __post_init__(self) -> None:
        check_ranges(self, self.RANGES)
        positive = (
            "speed",
            "grid",
            "wall_margin",
            "door_depth",
            "arrive_radius",
            "interior_clearance",
        )
        for name in positive:
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0):
                raise ConfigError(f"SupervisorConfig.{name}: must be positive, got {v!r}")
        if not 0 < self.turn_back_angle <= math.pi:
            raise ConfigError(
                "SupervisorConfig.turn_back_angle: must be in (0, pi], got "
                f"{self.turn_back_angle!r}"
            )
        if self.goal_dwell_steps < 0:
            raise ConfigError(
                "SupervisorConfig.goal_dwell_steps: must be >= 0 (0: interior point), got "
                f"{self.goal_dwell_steps!r}"
            )
        if not 0 <= self.smoothing < 1:
            raise ConfigError(
                f"SupervisorConfig.smoothing: must be in [0, 1), got {self.smoothing}"
            )
        if not 0 <= self.noise_start_prob < 1:
            raise ConfigError(
                f"SupervisorConfig.noise_start_prob: must be in [0, 1), got {self.noise_start_prob}"
            )
        if not 1 <= self.noise_min_len <= self.noise_max_len:
            raise ConfigError("SupervisorConfig.noise_min_len/noise_max_len: need 1 <= min <= max")
        if self.goal_set not in GOAL_SETS:
            raise ConfigError(
                f"SupervisorConfig.goal_set: must be one of {GOAL_SETS}, got {self.goal_set!r}"
            )
        if self.interior_points < 1 or self.max_segment_steps < 1:
            raise ConfigError("SupervisorConfig.interior_points/max_segment_steps: must be >= 1")


@numba.njit(cache=True, nogil=True)
def _index(lut: np.ndarray, room_id: int) -> int:
    """`World.room_index` of one id, from `World.index_lut`."""
    return lut[room_id] if 0 <= room_id < len(lut) else -1


@numba.njit(cache=True, nogil=True)
def _field_of(
    lut: np.ndarray,
    next_room: np.ndarray,
    door_field: np.ndarray,
    interior_field: np.ndarray,
    room: int,
    goal: int,
    interior: int,
) -> int:
    """The field a robot follows: its interior point's in the goal room, else the next door's."""
    ci, gi = _index(lut, room), _index(lut, goal)
    if ci == gi:
        return interior_field[gi, interior]
    return door_field[ci, _index(lut, next_room[ci, gi])]


@numba.njit(cache=True, nogil=True)
def _steer_kernel(
    dirs: np.ndarray,
    grid: float,
    tables: tuple,
    room: np.ndarray,
    goal: np.ndarray,
    interior: np.ndarray,
    pose: np.ndarray,
    readings: np.ndarray,
    front_mask: np.ndarray,
    avoid: np.ndarray,
    last: np.ndarray,
    gains: tuple,
    lim: float,
    out: np.ndarray,
) -> None:
    """The supervisor's commands (B, 2) into out; the equations are `Supervisor.steer`'s."""
    (
        speed,
        turn_gain,
        turn_back,
        avoid_gain,
        slowdown,
        smoothing,
    ) = gains
    lut, next_room, door_field, interior_field = tables
    for b in range(len(room)):
        f = _field_of(lut, next_room, door_field, interior_field, room[b], goal[b], interior[b])
        dx, dy = _direction(dirs, grid, f, pose[b, 0], pose[b, 1])
        err = math.atan2(dy, dx) - pose[b, 2]
        err = (err + math.pi) % (2 * math.pi) - math.pi
        if err < -turn_back:
            err = err + 2 * math.pi
        front = -np.inf
        for s in range(readings.shape[1]):
            if front_mask[s]:
                front = max(front, readings[b, s])
        v = speed * max(math.cos(err), 0.0) * (1.0 - slowdown * front)
        turn = turn_gain * err + avoid_gain * avoid[b]
        for k, c in enumerate((v - turn, v + turn)):
            c = smoothing * last[b, k] + (1.0 - smoothing) * c
            out[b, k] = min(max(c, -lim), lim)


# Braitenberg turn weights per sensor: obstacles on the right (negative angles) turn left.
def _avoid_weights(angles_deg: np.ndarray) -> np.ndarray:
    a = np.deg2rad(np.asarray(angles_deg, dtype=float))
    return -np.sign(a) * np.clip(np.cos(a), 0.0, None) ** 0.5 * (np.abs(a) < np.pi / 2 + 0.1)


@dataclass
class SupervisorState:
    """Per-robot supervisor state (B,): goal, interior target, burst counters, last command."""

    goal: np.ndarray
    interior: np.ndarray
    burst_left: np.ndarray
    burst_offset: np.ndarray
    last_command: np.ndarray


class Supervisor:
    """Batched teacher: `act(sim_state, readings)` -> (commands, executed commands, perturbed)."""

    def __init__(
        self,
        params: SimParams,
        config: SupervisorConfig | None = None,
        seed: int | np.random.SeedSequence = 0,
        fields: SteeringFields | None = None,
    ):
        self.params = params
        self.config = config or SupervisorConfig()
        ss = seed if isinstance(seed, np.random.SeedSequence) else np.random.SeedSequence(seed)
        field_ss, self._ss = ss.spawn(2)
        self.fields = fields or build_fields(params, self.config, np.random.default_rng(field_ss))
        self.rng = np.random.default_rng(self._ss)
        s = params.sensors
        self._w_avoid = _avoid_weights(np.asarray(s.angles_deg))
        self._front = np.abs(np.asarray(s.angles_deg)) < 60
        c, world = self.config, params.world
        # the kernels' fixed arguments
        self._lim = float(params.robot.max_speed)
        self._arrive_radius = float(c.arrive_radius)
        self._tables = (
            world.index_lut,
            world.next_room,
            self.fields.door_field,
            self.fields.interior_field,
        )
        self._gains = tuple(
            float(g)
            for g in (
                c.speed,
                c.turn_gain,
                c.turn_back_angle,
                c.avoid_gain,
                c.front_slowdown,
                c.smoothing,
            )
        )
        self.state: SupervisorState | None = None

    def reset(self, sim_state: SimState, goals: np.ndarray) -> None:
        """Start an episode towards goal room ids (B,)."""
        B = sim_state.n_robots
        self.state = SupervisorState(
            goal=np.zeros(B, dtype=np.int64),
            interior=np.zeros(B, dtype=np.int64),
            burst_left=np.zeros(B, dtype=np.int64),
            burst_offset=np.zeros((B, 2)),
            last_command=np.zeros((B, 2)),
        )
        self.set_goal(np.arange(B), goals)

    def set_goal(self, index: np.ndarray, goals: np.ndarray) -> None:
        """Give robots `index` (K,) new goal room ids (K,), each with a random interior point."""
        index = np.asarray(index, dtype=np.int64).reshape(-1)
        self.state.goal[index] = goals
        self.state.interior[index] = self.rng.integers(0, self.config.interior_points, index.size)

    def steer(self, sim_state: SimState, readings: np.ndarray) -> np.ndarray:
        """The supervisor's wheel commands (B, 2) for the current states and readings.

        Per robot, with d the unit direction of its field at its position, theta its heading,
        f the largest front reading (|angle| < 60 deg) and the `SupervisorConfig` gains:
        e = wrap(atan2(d_y, d_x) - theta) in [-pi, pi), + 2 pi if e < -turn_back_angle (facing
        away from the route it always turns left: near +-pi the shorter turn flips sign, and an
        imitator averaging both answers would stop turning);
        v = speed max(cos e, 0) (1 - front_slowdown f);
        turn = turn_gain e + avoid_gain (w_avoid . readings) (near an obstacle ahead the
        sensors decide);
        command = smoothing c_prev + (1 - smoothing) (v - turn, v + turn), clipped to the wheel
        limits.
        """
        f, st = self.fields, self.state
        out = np.empty((sim_state.n_robots, 2))
        _steer_kernel(
            f.dirs,
            f.grid,
            self._tables,
            sim_state.room,
            st.goal,
            st.interior,
            sim_state.pose,
            np.asarray(readings, dtype=np.float64),
            self._front,
            readings @ self._w_avoid,
            st.last_command,
            self._gains,
            self._lim,
            out,
        )
        return out

    def act(
        self, sim_state: SimState, readings: np.ndarray, perturb: bool = True
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Supervisor commands (B, 2), executed commands (B, 2) and the perturbation mask (B,)."""
        cfg, st = self.config, self.state
        self._next_points(sim_state)
        cmd = self.steer(sim_state, readings)
        st.last_command = cmd
        executed = cmd
        perturbed = np.zeros(sim_state.n_robots, dtype=bool)
        if perturb and cfg.noise_start_prob > 0:
            start = (st.burst_left == 0) & (
                self.rng.random(sim_state.n_robots) < cfg.noise_start_prob
            )
            n = int(start.sum())
            if n:
                st.burst_left[start] = self.rng.integers(
                    cfg.noise_min_len, cfg.noise_max_len + 1, n
                )
                turn = (
                    self.rng.choice([-1.0, 1.0], n) * self.rng.uniform(0.5, 1.0, n) * cfg.noise_turn
                )
                speed = self.rng.uniform(-1.0, 1.0, n) * cfg.noise_speed
                st.burst_offset[start] = np.column_stack([speed - turn, speed + turn])
            executed = np.empty_like(cmd)
            _apply_bursts(
                cmd,
                st.burst_left,
                st.burst_offset,
                self._lim,
                executed,
                perturbed,
            )
        return cmd, executed, perturbed

    def _next_points(self, sim_state: SimState) -> None:
        """A new interior point for robots that reached theirs (rather than circling it)."""
        near = np.zeros(sim_state.n_robots, dtype=bool)
        _at_point(
            sim_state.room,
            sim_state.pose,
            self.state.goal,
            self.state.interior,
            self.fields.interior_xy,
            self.params.world.index_lut,
            self._arrive_radius,
            near,
        )
        if near.any():
            n = int(near.sum())
            self.state.interior[near] = self.rng.integers(0, self.config.interior_points, n)


def task_rules(config: SupervisorConfig) -> TaskRules:
    """The rules of the task the supervisor's demonstrations are recorded under."""
    return TaskRules(
        dwell=int(config.goal_dwell_steps),
        goal_set=config.goal_set,
        max_steps=int(config.max_segment_steps),
        kidnap_delay=int(config.kidnap_delay) if config.kidnap_share > 0 else None,
        kidnap_share=float(config.kidnap_share),
        kidnap_spread=int(config.kidnap_spread),
    )


@numba.njit(cache=True, nogil=True)
def _apply_bursts(
    cmd: np.ndarray,
    burst_left: np.ndarray,
    burst_offset: np.ndarray,
    lim: float,
    executed: np.ndarray,
    perturbed: np.ndarray,
) -> None:
    """While a robot's burst lasts (one step used up here) it executes clip(cmd + offset)."""
    for b in range(len(cmd)):
        perturbed[b] = burst_left[b] > 0
        for k in range(2):
            c = cmd[b, k]
            executed[b, k] = min(max(c + burst_offset[b, k], -lim), lim) if perturbed[b] else c
        if perturbed[b]:
            burst_left[b] -= 1


@numba.njit(cache=True, nogil=True)
def _at_point(
    room: np.ndarray,
    pose: np.ndarray,
    goal: np.ndarray,
    interior: np.ndarray,
    interior_xy: np.ndarray,
    lut: np.ndarray,
    arrive_radius: float,
    near: np.ndarray,
) -> None:
    """near (B,): the robot is in its goal room within `arrive_radius` of its interior point."""
    for b in range(len(room)):
        if room[b] == goal[b]:
            target = interior_xy[_index(lut, goal[b]), interior[b]]
            near[b] = math.hypot(pose[b, 0] - target[0], pose[b, 1] - target[1]) < arrive_radius


__all__ = [
    "SteeringFields",
    "Supervisor",
    "SupervisorConfig",
    "SupervisorState",
    "build_fields",
    "task_rules",
]
