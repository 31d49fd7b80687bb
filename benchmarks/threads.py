"""The localization fit's two halves, reservoir run and readout sums, on 1 thread against N.

Usage: python benchmarks/threads.py [REPEATS] [N] [STEPS]  (default 3, all cores, 3125: the
E1 / E2 localization data, 32 sequences of 3,125 steps into the 1000-unit reservoir). Each
repeat times `Reservoir.run` and `RidgeAccumulator.add` (with the localization targets' per-output
mask) with 1 and with N threads; the states and sums must be the same bit for bit.
Last line: JSON {"threads", "repeats", "run_s": {...}, "sums_s": {...}, "speedup": {...},
"identical": bool}, medians in seconds.
"""

import json
import statistics
import sys
import time

import numpy as np

import rcnav.parallel as threads
from rcnav.esn.readout import RidgeAccumulator
from rcnav.esn.reservoir import Reservoir
from rcnav.parallel import available_cores, single_blas_thread


def main() -> None:
    repeats = int(sys.argv[1]) if len(sys.argv) > 1 else 3
    n = int(sys.argv[2]) if len(sys.argv) > 2 else available_cores()
    steps = int(sys.argv[3]) if len(sys.argv) > 3 else 3125
    rng = np.random.default_rng(0)
    res = Reservoir(n_inputs=8, n_units=1000, leak_rate=0.01, input_density=0.3, seed=1)
    U = rng.uniform(0, 1, (32, steps, 8))
    Y = np.where(rng.random((32, steps, 8)) < 0.25, 1.0, -1.0)
    mask = np.ones(Y.shape, bool)
    mask[:, : steps // 10, 4:] = False  # no previous room yet at the start of each sequence
    run_s: dict[int, list[float]] = {1: [], n: []}
    sums_s: dict[int, list[float]] = {1: [], n: []}
    out: dict[int, tuple[np.ndarray, ...]] = {}
    original = threads.thread_count
    try:
        with single_blas_thread():
            for _ in range(repeats):
                for k in (1, n):
                    threads.thread_count = lambda k=k: k
                    t = time.perf_counter()
                    X = res.run(U)
                    run_s[k].append(time.perf_counter() - t)
                    acc = RidgeAccumulator(1000, 8)
                    t = time.perf_counter()
                    acc.add(X, Y, mask=mask, washout=100)
                    sums_s[k].append(time.perf_counter() - t)
                    out[k] = (X[:, -1].copy(), acc._A, acc._B)
    finally:
        threads.thread_count = original
    identical = all(np.array_equal(a, b) for a, b in zip(out[1], out[n], strict=True))
    med = {
        name: {str(k): statistics.median(v) for k, v in d.items()}
        for name, d in (("run_s", run_s), ("sums_s", sums_s))
    }
    print(
        json.dumps(
            {
                "threads": n,
                "repeats": repeats,
                **med,
                "speedup": {
                    name: med[name]["1"] / med[name][str(n)] for name in ("run_s", "sums_s")
                },
                "identical": identical,
            }
        )
    )


if __name__ == "__main__":
    main()
