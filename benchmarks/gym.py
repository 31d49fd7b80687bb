"""Env-steps per second of the Gymnasium vector env against SyncVectorEnv and the bare simulator.

E2, 64 envs (robots), single-threaded, Braitenberg avoidance driving as in `benchmarks/sim.py`
(the same wheel commands in all three, from the readings): `RoomNavVectorEnv` with 64 envs
starting in goal rooms (episodes, rewards, autoresets included), the bare `Simulator` with B = 64
from the vector env's start poses, and Gymnasium's `SyncVectorEnv` over 64 `RoomNavEnv`s.
Needs `pip install "rcnav[gym]"`.

Last line: JSON {"vector_steps_per_s": ..., "vector_over_sync": ..., "vector_over_sim": ...}
(medians over blocks of steps taken in turns; ratios of the medians measured in this run).
"""

import os

for _v in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "NUMBA_NUM_THREADS"):
    os.environ[_v] = "1"

import json  # noqa: E402
import time  # noqa: E402

import gymnasium as gym  # noqa: E402
import numpy as np  # noqa: E402

from rcnav.env.simulator import Simulator  # noqa: E402
from rcnav.env.world import load_world  # noqa: E402
from rcnav.gym.env import RoomNavEnv  # noqa: E402
from rcnav.gym.vector import RoomNavVectorEnv  # noqa: E402

# Braitenberg avoidance on [0, 1] readings, as in benchmarks/sim.py (steps/s)
W_AVOID = np.array(
    [[-300, 300], [-250, 200], [-120, 80], [0, 0], [0, 0], [80, -120], [200, -250], [300, -300]],
    dtype=float,
)
N_ENVS = 64
MAX_SPEED = 300.0
BLOCK = 20
WARMUP_BLOCKS = 5
N_BLOCKS = 300


def sim_driver(world, seed: int, pose: np.ndarray):
    """One step of the bare simulator from poses (B, 3), as a function."""
    sim = Simulator(world, n_robots=N_ENVS, seed=seed)
    r = [sim.reset(pose=pose)]

    def step() -> None:
        r[0] = sim.step(200.0 + r[0] @ W_AVOID)

    return step


def env_driver(envs, seed: int):
    """One step of a vector env under the same driving, as a function."""
    obs = [envs.reset(seed=seed)[0]]

    def step() -> None:
        obs[0] = envs.step((200.0 + obs[0][:, :8] @ W_AVOID) / MAX_SPEED)[0]

    return step


def main() -> None:
    world = load_world("e2")
    # starts in goal rooms, as the bare simulator's
    vec = RoomNavVectorEnv(N_ENVS, world=world, start="goal")
    sync = gym.vector.SyncVectorEnv(
        [lambda: RoomNavEnv(world=world, start="goal") for _ in range(N_ENVS)]
    )
    drivers = {"vector": env_driver(vec, 0)}
    drivers["sim"] = sim_driver(world, 0, vec.core.state.pose.copy())
    drivers["sync"] = env_driver(sync, 0)
    # blocks of BLOCK steps taken in turns, so that the load of a shared machine falls on all
    # three alike; per-step time = the median block / BLOCK
    times: dict[str, list[float]] = {k: [] for k in drivers}
    for rnd in range(WARMUP_BLOCKS + N_BLOCKS):
        for name, step in drivers.items():
            t0 = time.perf_counter()
            for _ in range(BLOCK):
                step()
            if rnd >= WARMUP_BLOCKS:
                times[name].append(time.perf_counter() - t0)
    rate = {k: N_ENVS * BLOCK / float(np.median(v)) for k, v in times.items()}
    for k, v in rate.items():
        print(f"{k}: {v:,.0f} env-steps/s (median of {N_BLOCKS} blocks of {BLOCK} steps), 64 envs")
    out = {
        "sim_steps_per_s": rate["sim"],
        "vector_steps_per_s": rate["vector"],
        "sync_steps_per_s": rate["sync"],
        "vector_over_sync": rate["vector"] / rate["sync"],
        "vector_over_sim": rate["vector"] / rate["sim"],
        "n_envs": N_ENVS,
        "world": "e2",
    }
    print(json.dumps(out))


if __name__ == "__main__":
    main()
