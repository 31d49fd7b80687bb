"""Numba kernels of the task's step around the simulator's: commands and noise in, rewards out."""

from __future__ import annotations

import math

import numba as nb
import numpy as np


@nb.njit(cache=True, nogil=True)
def prepare(
    actions: np.ndarray,
    max_speed: float,
    commands: np.ndarray,
    noise: np.ndarray,
    pos: np.ndarray,
    z: np.ndarray,
) -> bool:
    """Wheel commands (N, 2) from actions clipped to [-1, 1], and each env's next noise row into
    z (N, n_sensors); False if an action is not finite."""
    for b in range(actions.shape[0]):
        for k in range(2):
            a = actions[b, k]
            if not math.isfinite(a):
                return False
            commands[b, k] = min(1.0, max(-1.0, a)) * max_speed
        z[b, :] = noise[b, pos[b], :]
    return True


@nb.njit(cache=True, nogil=True)
def task_step(
    pose: np.ndarray,
    room: np.ndarray,
    collisions: np.ndarray,
    goal: np.ndarray,
    lut: np.ndarray,
    first: np.ndarray,
    rest: np.ndarray,
    dist: np.ndarray,
    coll_seen: np.ndarray,
    steps: np.ndarray,
    limit: np.ndarray,
    readings: np.ndarray,
    obs: np.ndarray,
    active: np.ndarray,
    pos: np.ndarray,
    weights: tuple[float, float, float],
    room_ids: np.ndarray,
    n_goals: int,
    true_room: bool,
    reward: np.ndarray,
    terminated: np.ndarray,
    truncated: np.ndarray,
    block: int,
) -> bool:
    """Rewards, terminations, truncations (N,) and observations after a simulator step, in
    place; the task state of inactive envs is kept. True if some env's noise block is used up."""
    progress_w, bonus, penalty = weights
    s = readings.shape[1]
    refill = False
    for b in range(pose.shape[0]):
        c, g = lut[room[b]], lut[goal[b]]
        dx, dy = pose[b, 0] - first[c, g, 0], pose[b, 1] - first[c, g, 1]
        d = math.sqrt(dx * dx + dy * dy) + rest[c, g]
        new = collisions[b] - coll_seen[b]
        term = room[b] == goal[b]
        steps[b] += 1
        terminated[b] = term
        truncated[b] = steps[b] >= limit[b] and not term
        reward[b] = progress_w * (dist[b] - d) - penalty * new + (bonus if term else 0.0)
        if active[b]:
            dist[b] = d
            coll_seen[b] = collisions[b]
            pos[b] += 1
        if pos[b] >= block:
            refill = True
        obs[b, :s] = readings[b]
        if true_room:
            for r in range(room_ids.shape[0]):
                obs[b, s + n_goals + r] = 1.0 if room_ids[r] == room[b] else 0.0
    return refill
