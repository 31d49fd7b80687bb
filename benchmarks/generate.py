"""Time recording 500,000 supervisor samples in E1 (the paper's 4.5 simulated hours).

Last line: JSON {"samples_per_s": ..., "wall_s": ..., "simulated_hours": ...} (median of repeats).
"""

import os

for _v in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "NUMBA_NUM_THREADS"):
    os.environ[_v] = "1"

import json  # noqa: E402
import time  # noqa: E402

import numpy as np  # noqa: E402

from rcnav.env.world import load_world  # noqa: E402
from rcnav.teacher.recording import record  # noqa: E402


def main(samples: int = 500_000, repeats: int = 3) -> None:
    world = load_world("e1")
    record(world, 2_000, n_robots=32, seed=99)  # compile and warm caches
    walls, collisions = [], []
    for rep in range(repeats):
        t0 = time.perf_counter()
        data = record(world, samples, n_robots=32, seed=rep)
        walls.append(time.perf_counter() - t0)
        collisions.append(data.meta["collisions"])
        print(f"repeat {rep}: {walls[-1]:.2f} s, {data.meta['collisions']} collisions")
    wall = float(np.median(walls))
    print(
        json.dumps(
            {
                "samples": samples,
                "samples_per_s": samples / wall,
                "wall_s": wall,
                "simulated_hours": samples * 0.032 / 3600,
                "collisions": collisions,
                "robots": 32,
            }
        )
    )


if __name__ == "__main__":
    main()
