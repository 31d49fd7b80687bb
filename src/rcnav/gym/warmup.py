"""The evaluation's start: the supervisor drives an env's robot into a goal room first.

As in `rcnav.experiment.closed_loop`: the robot starts at a random pose in a random goal room A;
the supervisor (no perturbation bursts) drives it to another goal room B and on into B for
`TaskConfig.warmup_dwell` steps (or until it leaves B); the episode then starts there with a goal
room C other than B. A warm-up that times out (`time_limit`) starts again from a new A. The
observations of the warm-up (goal B) are returned, for a policy to listen to.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from rcnav.env.simulator import initial_state, read_sensors, sample_poses, step_inplace
from rcnav.env.task import time_limit
from rcnav.teacher.supervisor import SteeringFields, Supervisor, build_fields

if TYPE_CHECKING:
    from rcnav.gym.core import NavCore

#: the steering fields' interior points are drawn once per world from this seed
FIELDS_SEED = 0
MAX_TRIES = 100
_FIELDS: dict[tuple, SteeringFields] = {}


@dataclass
class WarmupResult:
    """Where a warm-up hands over: the robot's state, its readings, the episode's rooms."""

    pose: np.ndarray
    room: int
    prev_room: int
    in_contact: bool
    readings: np.ndarray
    obs: np.ndarray
    warmup_goal: int
    start_room: int
    goal: int


def shared_fields(core: NavCore, config) -> SteeringFields:
    """The supervisor's steering fields for the core's world, built once per process."""
    p = core.params
    key = (p.world.sha256, p.world.source, p.robot, p.sensors, config)
    if key not in _FIELDS:
        rng = np.random.default_rng(np.random.SeedSequence(FIELDS_SEED))
        _FIELDS[key] = build_fields(p, config, rng)
    return _FIELDS[key]


class Warmups:
    """Supervisor warm-ups of a core's envs, each on its own generators."""

    def __init__(self, core: NavCore):
        self.core = core
        self.config = core.config.supervisor
        self.fields = shared_fields(core, self.config)
        self._sups: dict[int, Supervisor] = {}

    def forget(self, i: int) -> None:
        """Drop env i's supervisor (its generators were reseeded)."""
        self._sups.pop(i, None)

    def _supervisor(self, i: int) -> Supervisor:
        if i not in self._sups:
            seed = self.core.streams[i].supervisor_seed
            self._sups[i] = Supervisor(self.core.params, self.config, seed=seed, fields=self.fields)
        return self._sups[i]

    def run(self, i: int, goal: int | None = None) -> WarmupResult:
        """Warm env i up; `goal` fixes the episode's goal room (the warm-up avoids it)."""
        core, rng = self.core, self.core.streams[i].task
        goals = core.goals
        for _ in range(MAX_TRIES):
            if goal is None:
                a = int(rng.choice(goals))
                b = int(rng.choice(goals[goals != a]))
            else:
                b = int(rng.choice(goals[goals != goal]))
                a = int(rng.choice(goals[goals != b]))
            out = self._drive(i, a, b)
            if out is None:
                continue
            state, readings, obs, rooms = out
            r = int(state.room[0])
            if r == goal:  # it left room b into the given goal room: try again
                continue
            if goal is None:
                options = goals[(goals != b) & (goals != r)]
                if options.size == 0:
                    options = goals[goals != r]
                goal = int(rng.choice(options))
            return WarmupResult(
                pose=state.pose[0].copy(),
                room=r,
                prev_room=int(state.prev_room[0]),
                in_contact=bool(state.in_contact[0]),
                readings=readings[0].copy(),
                obs=self._obs(obs, b, rooms),
                warmup_goal=b,
                start_room=b,
                goal=goal,
            )
        raise RuntimeError(f"the supervisor failed {MAX_TRIES} warm-ups in a row")

    def _drive(self, i: int, a: int, b: int):
        """The supervisor from a random pose in room a into room b; None if it timed out."""
        core = self.core
        p, cfg = core.params, core.config
        pose = sample_poses(p, [a], core.streams[i].task)
        state = initial_state(p, pose)
        readings = read_sensors(p, pose, core.next_noise(i)[None])
        sup = self._supervisor(i)
        sup.reset(state, goals=np.array([b]))
        limit = time_limit(p.world, pose[0, :2], p.world.route(a, b), cfg.robot)
        seen, rooms = [], []
        arrived = -1
        cmd = np.empty((1, 2))
        t = 0
        while True:
            seen.append(readings[0].copy())
            rooms.append(int(state.room[0]))
            cmd[:] = sup.act(state, readings, perturb=False)[0]
            step_inplace(p, state, cmd, core.next_noise(i)[None], readings)
            t += 1
            room = int(state.room[0])
            if arrived < 0:
                if room == b:
                    arrived = t
                elif t >= limit:
                    return None
            elif room != b or t - arrived > cfg.warmup_dwell:
                return state, readings, np.array(seen), np.array(rooms)

    def _obs(self, readings: np.ndarray, goal: int, rooms: np.ndarray) -> np.ndarray:
        """Observations (T, obs_dim) of a warm-up's readings (T, 8) with its goal room."""
        core = self.core
        s, G = core.n_sensors, len(core.goals)
        obs = np.zeros((len(readings), core.obs_dim))
        obs[:, :s] = readings
        obs[:, s : s + G] = core.goals[None, :] == goal
        if core.config.true_room:
            obs[:, s + G :] = core.world.room_ids[None, :] == rooms[:, None]
        return obs
