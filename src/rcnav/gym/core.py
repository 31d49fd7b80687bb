"""The room-navigation task on the batched simulator, without Gymnasium: N independent envs.

Env i draws from its own generators (`EnvStreams`: its start poses and goals, its sensor noise, its
supervisor), so its rollout does not depend on N or on the other envs, and one env is the batch
of one. `NavCore` holds the N envs' simulator state and steps them all at once.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from rcnav.env.robot import RobotParams, SensorParams
from rcnav.env.simulator import (
    SimParams,
    SimState,
    initial_state,
    read_sensors,
    sample_poses,
    step_inplace,
)
from rcnav.env.task import GoalDistance, time_limit
from rcnav.env.world import World
from rcnav.errors import ConfigError
from rcnav.gym.kernels import prepare, task_step
from rcnav.teacher.supervisor import SupervisorConfig

#: how an episode starts: a random pose in a random room, in a random goal room, or where the
#: supervisor hands over after a warm-up segment into a goal room (the evaluation's start)
START_MODES = ("random", "goal", "warmup")
NOISE_BLOCK = 256


@dataclass(frozen=True)
class TaskConfig:
    """Episode start, observation and reward settings (reward weights per cm and per event)."""

    start: str = "random"
    true_room: bool = False
    progress_weight: float = 0.1
    goal_bonus: float = 10.0
    collision_penalty: float = 1.0
    # the warm-up: the supervisor keeps its goal room this many steps after entering it
    # (the evaluation's dwell)
    warmup_dwell: int = 150
    robot: RobotParams = field(default_factory=RobotParams)
    sensors: SensorParams = field(default_factory=SensorParams)
    supervisor: SupervisorConfig = field(default_factory=SupervisorConfig)

    def __post_init__(self) -> None:
        if self.start not in START_MODES:
            raise ConfigError(f"start: must be one of {START_MODES}, got {self.start!r}")
        for name in ("progress_weight", "goal_bonus", "collision_penalty"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
                raise ConfigError(f"{name}: must be a finite number, got {v!r}")
        if not isinstance(self.true_room, bool):
            raise ConfigError(f"true_room: must be true or false, got {self.true_room!r}")
        d = self.warmup_dwell
        if isinstance(d, bool) or not isinstance(d, int) or d < 0:
            raise ConfigError(f"warmup_dwell: must be an integer >= 0, got {d!r}")


class EnvStreams:
    """One env's generators from one seed: task (starts, goals), sensor noise, supervisor."""

    def __init__(self, seed: int | np.random.SeedSequence | None):
        ss = seed if isinstance(seed, np.random.SeedSequence) else np.random.SeedSequence(seed)
        task_ss, noise_ss, self.supervisor_seed = ss.spawn(3)
        self.task = np.random.default_rng(task_ss)
        self.noise = np.random.default_rng(noise_ss)


def check_seed(seed: object, where: str = "seed") -> None:
    """ConfigError unless `seed` is None or an integer >= 0."""
    ok = seed is None or (isinstance(seed, int | np.integer) and not isinstance(seed, bool))
    if not ok or (seed is not None and seed < 0):
        raise ConfigError(f"{where}: must be None or an integer >= 0, got {seed!r}")


class NavCore:
    """N navigation envs in one world on one batched simulator state.

    Observations (N, 8 + G [+ R]) float64: the IR readings, the goal room one-hot over the world's
    goal rooms, and with `true_room` the current room one-hot over all rooms.
    """

    def __init__(self, world: World, n_envs: int, config: TaskConfig | None = None):
        if not (isinstance(n_envs, int | np.integer) and n_envs >= 1):
            raise ConfigError(f"n_envs: must be a positive integer, got {n_envs!r}")
        self.config = cfg = config or TaskConfig()
        self.world, self.n = world, int(n_envs)
        self.params = SimParams(world, cfg.robot, cfg.sensors)
        self.n_sensors = cfg.sensors.n_sensors
        self.goals = world.goal_rooms
        self.obs_dim = self.n_sensors + len(self.goals) + (world.n_rooms if cfg.true_room else 0)
        self.max_speed = float(cfg.robot.max_speed)
        self.distance = GoalDistance(world)
        n, s = self.n, self.n_sensors
        self.streams: list[EnvStreams] = [EnvStreams(None) for _ in range(n)]
        self.noise = np.empty((n, NOISE_BLOCK, s))
        self.noise_pos = np.zeros(n, dtype=np.int64)
        for i in range(n):
            self._refill(i)
        pose = np.zeros((n, 3))
        self.state = SimState(
            pose=pose,
            room=np.zeros(n, dtype=np.int64),
            prev_room=np.zeros(n, dtype=np.int64),
            collisions=np.zeros(n, dtype=np.int64),
            in_contact=np.zeros(n, dtype=np.bool_),
        )
        self.obs = np.zeros((n, self.obs_dim))
        self.readings = np.zeros((n, s))
        self.commands = np.zeros((n, 2))
        self.goal = np.zeros(n, dtype=np.int64)
        self.start_room = np.zeros(n, dtype=np.int64)
        self.steps = np.zeros(n, dtype=np.int64)
        self.limit = np.ones(n, dtype=np.int64)
        self.dist = np.zeros(n)
        self.coll_seen = np.zeros(n, dtype=np.int64)
        self._z = np.zeros((n, s))
        self._all = np.ones(n, dtype=np.bool_)
        self._weights = (
            float(cfg.progress_weight),
            float(cfg.goal_bonus),
            float(cfg.collision_penalty),
        )
        self._warmup = None
        self.started = np.zeros(n, dtype=bool)
        self._ready = False

    # ----- random streams
    def seed(self, i: int, seed: int | np.random.SeedSequence | None) -> None:
        """Give env i fresh generators from `seed` (None: fresh entropy)."""
        self.streams[i] = EnvStreams(seed)
        self._refill(i)
        if self._warmup is not None:
            self._warmup.forget(i)

    def next_noise(self, i: int) -> np.ndarray:
        """Env i's next row of sensor noise (n_sensors,)."""
        z = self.noise[i, self.noise_pos[i]].copy()
        self.noise_pos[i] += 1
        if self.noise_pos[i] >= NOISE_BLOCK:
            self._refill(i)
        return z

    def _refill(self, i: int) -> None:
        self.streams[i].noise.standard_normal(out=self.noise[i])
        self.noise_pos[i] = 0

    # ----- episodes
    def reset_env(self, i: int, options: dict | None = None) -> dict:
        """Start a new episode of env i; its observation goes to `obs[i]`; returns its info."""
        opts = dict(options or {})
        start = opts.pop("start", self.config.start)
        room = opts.pop("room", None)
        goal = opts.pop("goal", None)
        if opts:
            raise ConfigError(
                f"reset options: unknown {sorted(opts)} (known: start, room, goal, reset_mask)"
            )
        if start not in START_MODES:
            raise ConfigError(f"reset options: start must be one of {START_MODES}, got {start!r}")
        world, rng = self.world, self.streams[i].task
        info: dict = {}
        if room is not None and room not in world.room_ids:
            raise ConfigError(f"reset options: world {world.name!r} has no room {room!r}")
        if goal is not None and goal not in self.goals:
            raise ConfigError(
                f"reset options: goal {goal!r} is not one of world {world.name!r}'s goal rooms "
                f"{self.goals.tolist()}"
            )
        st = self.state
        if start == "warmup":
            if room is not None:
                raise ConfigError("reset options: a warm-up start chooses its own room")
            w = self._warmups().run(i, goal)
            st.pose[i], st.room[i], st.prev_room[i] = w.pose, w.room, w.prev_room
            st.in_contact[i] = w.in_contact
            self.readings[i] = w.readings
            start_room, goal = w.start_room, w.goal
            info["warmup_obs"] = w.obs
            info["warmup_goal"] = w.warmup_goal
        else:
            if room is None:
                room = int(rng.choice(world.room_ids if start == "random" else self.goals))
            pose = sample_poses(self.params, [room], rng)
            fresh = initial_state(self.params, pose)
            st.pose[i], st.room[i], st.prev_room[i] = fresh.pose[0], fresh.room[0], 0
            st.in_contact[i] = False
            self.readings[i] = read_sensors(self.params, pose, self.next_noise(i)[None])[0]
            start_room = int(fresh.room[0])
            if goal is None:
                others = self.goals[self.goals != start_room]
                goal = int(rng.choice(others))
        if goal == st.room[i]:
            raise ConfigError(f"reset options: the robot starts in its goal room {goal}")
        st.collisions[i] = 0
        self.coll_seen[i] = 0
        self.goal[i], self.start_room[i], self.steps[i] = goal, start_room, 0
        xy = st.pose[i : i + 1, :2]
        route = world.route(int(start_room), int(goal))
        self.limit[i] = time_limit(world, xy[0], route, self.config.robot)
        self.dist[i] = self.distance(xy, st.room[i : i + 1], self.goal[i : i + 1])[0]
        self._write_obs(np.array([i]))
        self.started[i] = True
        self._ready = bool(self.started.all())
        info.update(start_room=int(start_room), goal=int(goal))
        return info

    def goal_one_hot(self, goal: int) -> np.ndarray:
        """(G,) one-hot of a goal room id over the world's goal rooms."""
        return (self.goals == goal).astype(np.float64)

    def _write_obs(self, index: np.ndarray) -> None:
        s, G = self.n_sensors, len(self.goals)
        self.obs[index, :s] = self.readings[index]
        self.obs[index, s : s + G] = self.goals[None, :] == self.goal[index, None]
        if self.config.true_room:
            self.obs[index, s + G :] = self.world.room_ids[None, :] == self.state.room[index, None]

    def _warmups(self):
        if self._warmup is None:
            from rcnav.gym.warmup import Warmups

            self._warmup = Warmups(self)
        return self._warmup

    def step(
        self, actions: np.ndarray, active: np.ndarray | None = None
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Step every env under actions (N, 2) in [-1, 1]; `obs` is updated in place.

        Envs where `active` (N,) is False are moved too but draw no noise and keep their task
        state (they are reset next). Returns rewards (N,), terminated (N,), truncated (N,).
        """
        if not self._ready:
            raise RuntimeError("call reset() before step()")
        a = actions if isinstance(actions, np.ndarray) else np.asarray(actions, dtype=np.float64)
        if a.shape != (self.n, 2) or a.dtype.kind != "f":
            a = np.asarray(a, dtype=np.float64)
            if a.shape != (self.n, 2):
                raise ConfigError(f"actions: expected shape ({self.n}, 2), got {a.shape}")
        if not prepare(a, self.max_speed, self.commands, self.noise, self.noise_pos, self._z):
            raise ConfigError("actions: wheel speeds must be finite (got NaN or inf)")
        st, cfg = self.state, self.config
        step_inplace(self.params, st, self.commands, self._z, self.readings)
        reward = np.empty(self.n)
        terminated = np.empty(self.n, dtype=bool)
        truncated = np.empty(self.n, dtype=bool)
        refill = task_step(
            st.pose,
            st.room,
            st.collisions,
            self.goal,
            self.world.index_lut,
            self.distance.first,
            self.distance.rest,
            self.dist,
            self.coll_seen,
            self.steps,
            self.limit,
            self.readings,
            self.obs,
            self._all if active is None else np.ascontiguousarray(active, dtype=np.bool_),
            self.noise_pos,
            self._weights,
            self.world.room_ids,
            len(self.goals),
            cfg.true_room,
            reward,
            terminated,
            truncated,
            NOISE_BLOCK,
        )
        if refill:
            for i in np.flatnonzero(self.noise_pos >= NOISE_BLOCK):
                self._refill(int(i))
        return reward, terminated, truncated

    def step_info(self, i: int) -> dict:
        """Env i's info after a step: room, distance to the goal, collisions of the episode."""
        return {
            "room": int(self.state.room[i]),
            "goal": int(self.goal[i]),
            "distance": float(self.dist[i]),
            "collisions": int(self.state.collisions[i]),
            "steps": int(self.steps[i]),
            "time_limit": int(self.limit[i]),
        }


__all__ = ["START_MODES", "EnvStreams", "NavCore", "TaskConfig", "check_seed"]
