"""Stage timings of `rcnav reproduce` for a world (default e1; pass e2 or a path as argv[1]).

argv[2], optional: the reservoirs' dtype (float64, the default, or float32: `--dtype`).

Last line: JSON {"world": ..., "wall_s": ..., "stages": {...}, "reference_s": [...],
"shortest_path": ..., ...}. `reference_s`: a yardstick (100,000 supervisor samples in E1,
32 robots) timed just before and just after, to compare runs of one version on machines of varying
speed; `machine_s`: a fixed NumPy workload, the same for every version of the package.
"""

import dataclasses
import json
import sys
import tempfile
import time

import numpy as np
from threadpoolctl import threadpool_limits

from rcnav.env.world import load_world
from rcnav.experiment.config import ExperimentConfig
from rcnav.experiment.reproduce import reproduce
from rcnav.teacher.recording import record


def reference() -> float:
    """Seconds for 100,000 supervisor samples in E1 (32 robots, seed 99)."""
    t = time.perf_counter()
    record(load_world("e1"), 100_000, n_robots=32, seed=99)
    return time.perf_counter() - t


def machine() -> float:
    """Seconds for a fixed NumPy workload that no rcnav change alters (one BLAS thread).

    1,000 steps of a 1000-unit tanh recurrence on 16 states, each followed by 30 small array
    operations: the two kinds of work of the drives (memory-bound products, per-step overhead).
    """
    rng = np.random.default_rng(0)
    W = rng.standard_normal((1000, 1000)) / 40.0
    x = np.zeros((16, 1000))
    u = rng.standard_normal((16, 1000))
    small = rng.standard_normal((32, 2))
    t = time.perf_counter()
    with threadpool_limits(1):
        for _ in range(1000):
            x = np.tanh(x @ W + u)
            for _ in range(10):
                small = np.clip(np.where(small > 0, small * 0.5, small + 1.0), -5, 5)
    return time.perf_counter() - t


def main() -> None:
    world = load_world(sys.argv[1] if len(sys.argv) > 1 else "e1")
    dtype = sys.argv[2] if len(sys.argv) > 2 else "float64"
    cfg = ExperimentConfig()
    cfg = dataclasses.replace(cfg, hierarchy=cfg.hierarchy.with_dtype(dtype))
    reproduce(world, tempfile.mkdtemp(), ExperimentConfig.quick(), figures=False)  # JIT warm-up
    before, machine_before = reference(), machine()
    t0 = time.perf_counter()
    with tempfile.TemporaryDirectory() as out:
        rep = reproduce(world, out, cfg)
    wall = time.perf_counter() - t0
    after, machine_after = reference(), machine()
    nav = rep["navigation"]
    print(
        json.dumps(
            {
                "world": world.name,
                "dtype": dtype,
                "wall_s": wall,
                "stages": rep["timings"],
                "reference_s": [before, after],
                "machine_s": [machine_before, machine_after],
                "localization_current": rep["localization"]["current_accuracy"],
                "localization_previous": rep["localization"]["previous_accuracy"],
                "shortest_path": nav["shortest_path"],
                "completed": nav["completed"],
                "runs": nav["runs"],
                "collisions": nav["collisions"],
            }
        )
    )


if __name__ == "__main__":
    main()
