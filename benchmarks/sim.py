"""Robot-steps per second in E2 with sensors read every step, B = 1 and B = 64 (single-threaded),
without obstacles and with 4 and 16 discs (half of them static, half moving at 10 cm/s, one a
room).

    python3 benchmarks/sim.py [N ...]      # the obstacle counts to run (default 0 4 16)

Last line: JSON {"robot_steps_per_s_b1": ..., "robot_steps_per_s_b64": ..., ...,
"robot_steps_per_s_b1_obstacles4": ..., ...} (medians; the keys without a count are the
obstacle-free ones).
"""

import os

for _v in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "NUMBA_NUM_THREADS"):
    os.environ[_v] = "1"

import json  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402

import numpy as np  # noqa: E402

from rcnav.env.obstacles import random_discs  # noqa: E402
from rcnav.env.simulator import Simulator  # noqa: E402
from rcnav.env.world import World, load_world  # noqa: E402

# Braitenberg avoidance on [0, 1] readings (ps0..ps7 right to left): near obstacles on the right
# slow the left wheel and speed the right one, and vice versa.
W_AVOID = np.array(
    [[-300, 300], [-250, 200], [-120, 80], [0, 0], [0, 0], [80, -120], [200, -250], [300, -300]],
    dtype=float,
)


def run(world, n_robots: int, steps: int, seed: int) -> tuple[float, int]:
    """Drive `n_robots` for `steps`; returns robot-steps/s and collisions."""
    sim = Simulator(world, n_robots=n_robots, seed=seed)
    r = sim.reset()
    for _ in range(50):
        r = sim.step(200.0 + r @ W_AVOID)
    t0 = time.perf_counter()
    for _ in range(steps):
        r = sim.step(200.0 + r @ W_AVOID)
    dt = time.perf_counter() - t0
    return n_robots * steps / dt, int(sim.state.collisions.sum())


def with_discs(world: World, n: int) -> World:
    """`world` with n discs, one a room: the first n / 2 static, the others moving."""
    rng = np.random.default_rng(0)
    rooms = world.room_ids.tolist()
    if n > len(rooms) * 2:
        raise SystemExit(f"at most {len(rooms) * 2} obstacles in {world.name}")
    half = n // 2
    static = random_discs(world, rng, 1, rooms=rooms[:half])
    world = world.with_obstacles(static)
    return world.with_obstacles(random_discs(world, rng, 1, speed=10.0, rooms=rooms[: n - half]))


def main() -> None:
    counts = [int(a) for a in sys.argv[1:]] or [0, 4, 16]
    base = load_world("e2")
    out = {}
    for n in counts:
        world = with_discs(base, n) if n else base
        tag = f"_obstacles{n}" if n else ""
        for b, steps in ((1, 20_000), (64, 2_000)):
            rates, coll = [], 0
            for rep in range(5):
                rate, c = run(world, b, steps, seed=rep)
                rates.append(rate)
                coll += c
            out[f"robot_steps_per_s_b{b}{tag}"] = float(np.median(rates))
            out[f"collision_events_b{b}{tag}"] = coll
            print(
                f"{n} obstacles, B={b}: median {np.median(rates):,.0f} robot-steps/s over "
                f"{len(rates)} repeats"
            )
    out["world"] = "e2"
    print(json.dumps(out))


if __name__ == "__main__":
    main()
