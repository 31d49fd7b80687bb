"""The navigation task: goal rooms in sequence, the dwell, time limits, kidnapping, restarts and
the record of each run, for a batch of robots on one `Simulator`.

One segment of a robot's drive is the route from where it got its goal to the goal room. On
reaching the goal room the robot keeps its goal for `TaskRules.dwell` steps (it drives into the
room), or until it leaves the room again if that comes first; then it gets its next goal, drawn
at random among the other goal rooms (or all rooms) unless a goal sequence is given. A segment
times out after its time limit (`time_limit` of its route, or a fixed number of steps). With
`restart` a timed-out robot is moved to a random pose in a random goal room (fresh state) and
begins an unscored warm-up segment; with `warmup` every robot's first segment is one too. With
`kidnap_delay` a robot is moved, that many steps after a scored segment's goal was given, to a
random pose in a room drawn by `kidnap_to`: "random", any room (corridors included) that is
neither its current room nor its goal; "paper", as in the paper's Fig. 6c, another goal room that
is neither its goal nor the room the segment began in (in E1 from room 3 with the new goal 1 the
robot lands in room 2). With `any_start` every scored segment is preceded by an unscored one to
its start room: the robots take (start room, goal room) pairs in turn from a shuffled cycle of
every pair (intermediate rooms included as starts), so that each pair is driven about as often.
Every finished scored segment becomes a `Run`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numba
import numpy as np

from rcnav.env.robot import RobotParams
from rcnav.env.simulator import Simulator, sample_poses
from rcnav.env.world import World
from rcnav.errors import ConfigError

#: where goals are drawn: among the world's goal rooms or among all its rooms
GOAL_SETS = ("goal", "all")
#: where a kidnapped robot is put down (`TaskRules.kidnap_to`)
KIDNAP_PROTOCOLS = ("paper", "random")


def time_limit(
    world: World, start_xy: np.ndarray, rooms: list[int], robot: RobotParams | None = None
) -> int:
    """Steps allowed for a route `rooms` from `start_xy` (2,): 3x the doorway polyline length
    (`World.path_length`) at 70 % of top speed, plus 20 s."""
    robot = robot or RobotParams()
    length = world.path_length(rooms, np.asarray(start_xy))
    per_step = 0.7 * robot.max_cm_s * robot.dt
    return int(3 * length / per_step + 20 / robot.dt)


class GoalDistance:
    """Door-graph geodesic distance (cm) to a goal room: `World.path_length` along
    `World.route(room, goal)` from a point, as tables for batches."""

    def __init__(self, world: World):
        self.world = world
        R = world.n_rooms
        centroids = np.array([r.polygon.mean(0) for r in world.rooms])
        # the first point to head for (next door's centre, or the goal centroid inside the goal
        # room) and the polyline length from there, per (current index, goal index)
        self.first = np.empty((R, R, 2))
        self.rest = np.zeros((R, R))
        for c, cid in enumerate(world.room_ids):
            for g, gid in enumerate(world.room_ids):
                route = world.route(int(cid), int(gid))
                if len(route) == 1:
                    self.first[c, g] = centroids[g]
                    continue
                door = np.asarray(world.door_between(route[0], route[1]).center, dtype=float)
                self.first[c, g] = door
                self.rest[c, g] = world.path_length(route[1:], door)

    def __call__(self, xy: np.ndarray, room: np.ndarray, goal: np.ndarray) -> np.ndarray:
        """Distances (B,) of points (B, 2) in room ids (B,) to goal room ids (B,)."""
        c = self.world.index_lut[room]
        g = self.world.index_lut[goal]
        d = xy - self.first[c, g]
        return np.sqrt(d[:, 0] ** 2 + d[:, 1] ** 2) + self.rest[c, g]


def goal_choices(world: World, goal_set: str) -> np.ndarray:
    """Room ids goals are drawn from: the goal rooms ("goal") or every room ("all")."""
    if goal_set not in GOAL_SETS:
        raise ConfigError(f"goal_set: must be one of {GOAL_SETS}, got {goal_set!r}")
    return world.goal_rooms if goal_set == "goal" else world.room_ids


@dataclass(frozen=True)
class TaskRules:
    """How goals are given, how long a segment may take and what happens after a failure."""

    dwell: int = 150
    """steps a robot keeps its goal after entering the goal room (leaving the room ends it)"""
    goal_set: str = "goal"
    """where goals are drawn: "goal" (the goal rooms) or "all" (every room)"""
    max_steps: int | None = None
    """a fixed time limit of every segment in steps; None: `time_limit` of the segment's route"""
    restart: bool = False
    """a timed-out robot restarts at a random pose in a random goal room (fresh state)"""
    warmup: bool = False
    """a robot's first segment, and the one after a restart, is an unscored warm-up"""
    kidnap_delay: int | None = None
    """steps after a scored segment's goal is given at which the robot is kidnapped; None: never"""
    kidnap_to: str = "random"
    """where a kidnapped robot is put down: "random" (any other room) or "paper" (Fig. 6c)"""
    kidnap_share: float = 1.0
    """share of the scored segments with a kidnap, drawn segment by segment (1: every one)"""
    kidnap_spread: int = 0
    """the kidnap comes a uniform draw of 0 to this many steps after `kidnap_delay`"""
    any_start: bool = False
    """scored segments begin anywhere: each follows an unscored one to its start room, the
    (start room, goal room) pairs taken in turn from a shuffled cycle of all of them"""

    def __post_init__(self) -> None:
        if not 0.0 <= self.kidnap_share <= 1.0:
            share = self.kidnap_share
            raise ConfigError(f"TaskRules.kidnap_share: must be in [0, 1], got {share!r}")
        for name, least in (
            ("dwell", 0),
            ("max_steps", 1),
            ("kidnap_delay", 1),
            ("kidnap_spread", 0),
        ):
            v = getattr(self, name)
            if v is None and name != "dwell":
                continue
            if isinstance(v, bool) or not isinstance(v, int | np.integer) or v < least:
                raise ConfigError(f"TaskRules.{name}: must be an integer >= {least}, got {v!r}")
        if self.kidnap_to not in KIDNAP_PROTOCOLS:
            raise ConfigError(
                f"TaskRules.kidnap_to: must be one of {KIDNAP_PROTOCOLS}, got {self.kidnap_to!r}"
            )
        if self.goal_set not in GOAL_SETS:
            raise ConfigError(
                f"TaskRules.goal_set: must be one of {GOAL_SETS}, got {self.goal_set!r}"
            )


@dataclass
class Run:
    """One scored route segment."""

    robot: int
    start_room: int
    goal: int
    rooms: list[int]
    completed: bool
    shortest: bool
    collisions: int
    steps: int
    limit: int
    kidnapped_to: int = 0
    start_step: int = 0
    stuck: bool = False
    kidnap_step: int = -1
    """steps into the run at which the robot was kidnapped; -1: not kidnapped"""
    relocalized: int = -1
    """steps from the kidnap until the predicted current room was right; -1: not measured"""

    def category(self) -> str:
        """'ok', 'detour' (not shortest), 'timeout', 'stuck' (timed out standing) or 'collision'."""
        if self.collisions:
            return "collision"
        if not self.completed:
            return "stuck" if self.stuck else "timeout"
        return "ok" if self.shortest else "detour"


@dataclass
class TaskEvents:
    """What one `NavigationTask.update` changed: finished scored runs and three masks (B,)."""

    runs: list[Run]
    new_goal: np.ndarray
    restarted: np.ndarray
    kidnapped: np.ndarray


class NavigationTask:
    """The task's state for the B robots of `sim`; `reset` after the simulator's, `update` after
    each of its steps.

    Arrays (B,): `goal`, `segment` (segments begun), `scored` (the current segment counts),
    `seg_start` (its first step), `limit` (its steps allowed), `done` (a goal sequence is used up).
    Draws (goals, kidnap and restart rooms and poses) come from `rng`.
    """

    def __init__(
        self,
        sim: Simulator,
        rules: TaskRules | None = None,
        rng: np.random.Generator | None = None,
        goals: np.ndarray | None = None,
    ):
        self.sim, self.rules = sim, rules or TaskRules()
        self.rng = rng if rng is not None else np.random.default_rng(0)
        self.world = sim.world
        self.choices = goal_choices(self.world, self.rules.goal_set)
        B = sim.n_robots
        self.sequence = None if goals is None else np.asarray(goals, dtype=np.int64).reshape(B, -1)
        if self.sequence is not None and not np.isin(self.sequence, self.world.room_ids).all():
            raise ConfigError(f"goals: not rooms of world {self.world.name!r}: {self.sequence}")
        self.t = 0
        self.goal = np.zeros(B, dtype=np.int64)
        self.segment = np.zeros(B, dtype=np.int64)
        self.scored = np.zeros(B, dtype=bool)
        self.seg_start = np.zeros(B, dtype=np.int64)
        self.limit = np.zeros(B, dtype=np.int64)
        self.done = np.zeros(B, dtype=bool)
        self.restarts = 0
        self._dwell_left = np.full(B, -1, dtype=np.int64)
        self._kidnap_at = np.full(B, -1, dtype=np.int64)
        self._kidnapped_to = np.zeros(B, dtype=np.int64)
        self._kidnap_step = np.full(B, -1, dtype=np.int64)
        self._seg_coll = np.zeros(B, dtype=np.int64)
        self._last_room = np.zeros(B, dtype=np.int64)
        self._rooms: list[list[int]] = [[] for _ in range(B)]
        # any_start: every (start, goal) pair, the cycle's order and place, each robot's next goal
        self._pairs = [(int(a), int(g)) for a in self.world.room_ids for g in self.world.goal_rooms]
        self._pairs = [(a, g) for a, g in self._pairs if a != g]
        self._cycle: list[int] = []
        self._next_goal = np.zeros(B, dtype=np.int64)
        self._code = np.zeros(B, dtype=np.int64)

    @property
    def n_robots(self) -> int:
        """B."""
        return self.sim.n_robots

    def rooms(self, b: int) -> list[int]:
        """The rooms robot b visited in its current segment."""
        return list(self._rooms[b])

    def reset(self) -> None:
        """Give every robot its first goal (the sequence's or drawn) where the simulator put it."""
        st = self.sim.state
        self.t = 0
        self.scored[:] = not self.rules.warmup
        for b in range(self.n_robots):
            r = int(st.room[b])
            self.goal[b] = (
                self.sequence[b, 0] if self.sequence is not None else self._draw_goal(b, r)
            )
            self._begin(b, r, r)

    def _draw_goal(self, b: int, current: int) -> int:
        """A goal for robot b's next segment, never the room it begins in: one of `choices`, or
        with `any_start` the next pair's start room (unscored) or its goal room (scored)."""
        if self.rules.any_start:
            return self._next_pair(b, current)
        return int(self.rng.choice(self.choices[self.choices != current]))

    def _first_elsewhere(self, b: int, current: int) -> None:
        """any_start: a first (warm-up) segment must drive somewhere, so a pair that starts where
        the robot already is goes back into the cycle for later and another is taken."""
        for _ in range(len(self._pairs)):
            if self.goal[b] != current:
                return
            self._cycle.insert(0, self._pairs.index((current, int(self._next_goal[b]))))
            self.goal[b] = self._next_pair(b, current)

    def _next_pair(self, b: int, current: int) -> int:
        """any_start: the start room of robot b's next pair (unscored segments; it may be where
        the robot is) or the pair's goal room (scored ones)."""
        goals = self.world.goal_rooms
        if self.scored[b]:
            g = int(self._next_goal[b])
            return g if g and g != current else int(self.rng.choice(goals[goals != current]))
        if not self._cycle:
            self._cycle = list(self.rng.permutation(len(self._pairs))[::-1])
        start, self._next_goal[b] = self._pairs[self._cycle.pop()]
        return start

    def _limit(self, b: int, rooms: list[int]) -> int:
        if self.rules.max_steps is not None:
            return int(self.rules.max_steps)
        sim = self.sim
        return time_limit(self.world, sim.state.pose[b, :2], rooms, sim.params.robot)

    def _begin(self, b: int, start: int, r: int) -> None:
        """Robot b's new segment from room `start` (it is in room `r`) to `goal[b]`, now."""
        self.segment[b] += 1
        self._dwell_left[b] = -1
        self.seg_start[b] = self.t
        self._rooms[b] = [start] if start == r else [start, r]
        self._last_room[b] = r
        self._seg_coll[b] = self.sim.state.collisions[b]
        self._kidnapped_to[b] = 0
        self._kidnap_step[b] = -1
        self.limit[b] = self._limit(b, self.world.route(start, int(self.goal[b])))
        self._kidnap_at[b] = self._kidnap_time(b)

    def _kidnap_time(self, b: int) -> int:
        """Steps into robot b's new segment at which it is kidnapped (-1: not in this one)."""
        rules = self.rules
        if rules.kidnap_delay is None or not self.scored[b]:
            return -1
        at = rules.kidnap_delay
        if rules.kidnap_spread:
            at += int(self.rng.integers(0, rules.kidnap_spread + 1))
        if rules.kidnap_share < 1.0 and self.rng.random() >= rules.kidnap_share:
            return -1
        return at

    def update(self) -> TaskEvents:
        """Advance the task by the simulator's last step: rooms, kidnaps, arrivals, time-outs."""
        self.t += 1
        B = self.n_robots
        ev = TaskEvents([], np.zeros(B, bool), np.zeros(B, bool), np.zeros(B, bool))
        code = self._code
        n = _step_codes(
            self.t,
            self.sim.state.room,
            self._last_room,
            self._dwell_left,
            self._kidnap_at,
            self.seg_start,
            self.goal,
            self.limit,
            self.done,
            code,
        )
        if not n:
            return ev
        touched = np.flatnonzero(code)
        for b in touched[(code[touched] & ENTERED) > 0]:
            self._rooms[b].append(int(self._last_room[b]))
        for b in touched:
            c = int(code[b])
            if c & KIDNAP:
                self._kidnap(b, ev)
            elif c & END:
                self._end(b, bool(c & ARRIVED), bool(c & TIMEOUT), bool(c & LEFT), ev)
        return ev

    def kidnap_options(self, b: int) -> list[int]:
        """Rooms robot b may be put down in if it is kidnapped now (`TaskRules.kidnap_to`)."""
        r, goal, ids = int(self.sim.state.room[b]), int(self.goal[b]), self.world.room_ids
        if self.rules.kidnap_to == "paper":
            away = (r, int(self._rooms[b][0]), goal)
            options = [int(x) for x in self.world.goal_rooms if x not in away]
            if options:
                return options
        # a two-room world leaves only the robot's own room
        return [int(x) for x in ids if x != r and x != goal] or [int(x) for x in ids if x != goal]

    def _kidnap(self, b: int, ev: TaskEvents) -> None:
        goal = int(self.goal[b])
        dest = int(self.rng.choice(self.kidnap_options(b)))
        self.sim.teleport([b], sample_poses(self.sim.params, [dest], self.rng))
        self._kidnapped_to[b] = dest
        self._kidnap_at[b] = -1
        self._rooms[b] = [dest]
        self._last_room[b] = dest
        elapsed = self.t - int(self.seg_start[b])
        self._kidnap_step[b] = elapsed
        self.limit[b] = elapsed + self._limit(b, self.world.route(dest, goal))
        ev.kidnapped[b] = True

    def _end(self, b: int, arrived: bool, timeout: bool, left_goal: bool, ev: TaskEvents) -> None:
        """Robot b's segment ended (arrived, timed out) or its goal-room visit did."""
        st, rules = self.sim.state, self.rules
        r = int(st.room[b])
        if arrived or timeout:
            was_scored = bool(self.scored[b])
            if was_scored:
                ev.runs.append(self._run(b, arrived))
            if timeout and rules.restart:
                r = int(self.rng.choice(self.world.goal_rooms))
                self.sim.teleport([b], sample_poses(self.sim.params, [r], self.rng), fresh=True)
                self.restarts += 1
                ev.restarted[b] = True
            if rules.any_start:  # a scored segment after each arrival of an unscored one
                self.scored[b] = arrived and not was_scored
            else:
                self.scored[b] = arrived or not rules.restart
            self._dwell_left[b] = rules.dwell if arrived else 0
        if self._dwell_left[b] != 0:
            return
        start = int(self.goal[b]) if left_goal else r
        k = int(self.segment[b])
        if self.sequence is not None and k >= self.sequence.shape[1]:
            self.done[b] = True
            self._dwell_left[b] = -1
            return
        if self.sequence is not None:
            self.goal[b] = self.sequence[b, k]
        else:
            self.goal[b] = self._draw_goal(b, start)
        self._begin(b, start, int(st.room[b]))
        ev.new_goal[b] = True

    def _run(self, b: int, arrived: bool) -> Run:
        rooms, kid = list(self._rooms[b]), int(self._kidnapped_to[b])
        return Run(
            robot=int(b),
            start_room=kid or rooms[0],
            goal=int(self.goal[b]),
            rooms=rooms,
            completed=arrived,
            shortest=bool(arrived and self.world.is_shortest(rooms)),
            collisions=int(self.sim.state.collisions[b] - self._seg_coll[b]),
            steps=int(self.t - self.seg_start[b]),
            limit=int(self.limit[b]),
            kidnapped_to=kid,
            start_step=int(self.seg_start[b]),
            kidnap_step=int(self._kidnap_step[b]),
        )


#: `_step_codes`' flags of a robot's step
ENTERED, KIDNAP, ARRIVED, TIMEOUT, LEFT, END = 1, 2, 4, 8, 16, 32


@numba.njit(cache=True, nogil=True)
def _step_codes(t, room, last_room, dwell_left, kidnap_at, seg_start, goal, limit, done, code):
    """One step of the task's bookkeeping for every robot, in place; code (B,) gets each robot's
    flags (0: nothing happened). Returns how many robots have a flag.

    A robot not dwelling that changed room ENTERED it (`last_room` follows); one due for its
    kidnap is KIDNAP (and nothing else); a dwelling robot in its goal room counts its dwell down,
    one that left it ends its visit (LEFT, END); a moving robot in its goal room ARRIVED, else
    past its limit timed out (TIMEOUT); a dwell that reached zero ends too (END).
    """
    n = 0
    for b in range(len(room)):
        c = 0
        if not done[b]:
            if dwell_left[b] < 0 and room[b] != last_room[b]:
                last_room[b] = room[b]
                c |= ENTERED
            if kidnap_at[b] >= 0 and t - seg_start[b] == kidnap_at[b]:
                c |= KIDNAP
            elif dwell_left[b] > 0:
                if room[b] == goal[b]:
                    dwell_left[b] -= 1
                else:
                    dwell_left[b] = 0
                    c |= LEFT | END
            elif dwell_left[b] < 0:
                if room[b] == goal[b]:
                    c |= ARRIVED | END
                elif t - seg_start[b] >= limit[b]:
                    c |= TIMEOUT | END
            else:
                c |= END
        code[b] = c
        n += c != 0
    return n


__all__ = [
    "GOAL_SETS",
    "KIDNAP_PROTOCOLS",
    "GoalDistance",
    "NavigationTask",
    "Run",
    "TaskEvents",
    "TaskRules",
    "goal_choices",
    "time_limit",
]
