"""The navigation memory reservoir's step, dense W against sparse W (`connectivity` 0.05).

E2's controller as it runs the memory reservoir: two members of 800 units side by side
(block-diagonal W, 1600 units), 16 robots, the navigation input of E2 (38 inputs), one update at a
time through `Reservoir.step`, and a whole sequence through `Reservoir.run` (the teacher-forced
states of the navigation fit). Single-threaded; rounds interleave the cases; medians. The dense
case is the previous default (its W runs block by block with BLAS), the sparse one the default
(its W' runs as a compressed sparse row matrix in a numba kernel).

Usage: python benchmarks/sparse.py [--steps 2000] [--rounds 5]. Last line: JSON.
"""

import os

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ[_var] = "1"

import argparse  # noqa: E402
import json  # noqa: E402
import statistics  # noqa: E402
import time  # noqa: E402

import numpy as np  # noqa: E402

from rcnav.esn.reservoir import Reservoir, ReservoirConfig  # noqa: E402
from rcnav.rchc.model import stacked_reservoirs  # noqa: E402

UNITS, MEMBERS, ROBOTS, INPUTS = 800, 2, 16, 38


def memory(connectivity: float) -> Reservoir:
    """Two 800-unit memory members side by side, as E2's default model holds them."""
    return stacked_reservoirs(
        [
            Reservoir(
                ReservoirConfig(
                    n_inputs=INPUTS,
                    n_units=UNITS,
                    leak_rate=0.1,
                    spectral_radius=0.9,
                    input_density=0.5,
                    seed=k,
                    connectivity=connectivity,
                )
            )
            for k in range(MEMBERS)
        ]
    )


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--steps", type=int, default=2000)
    p.add_argument("--rounds", type=int, default=5)
    args = p.parse_args()
    U = np.random.default_rng(0).uniform(-1, 1, (ROBOTS, args.steps, INPUTS))
    cases = {"dense": memory(1.0), "sparse": memory(0.05)}
    times: dict[str, list[float]] = {f"{k}_{m}": [] for k in cases for m in ("step", "run")}
    for _ in range(args.rounds):
        for name, res in cases.items():
            x = np.zeros((ROBOTS, res.n_units))
            t = time.perf_counter()
            for s in range(args.steps):
                x = res.step(x, U[:, s])
            times[f"{name}_step"].append((time.perf_counter() - t) / args.steps)
            t = time.perf_counter()
            res.run(U)
            times[f"{name}_run"].append((time.perf_counter() - t) / args.steps)
    med = {k: statistics.median(v) * 1e3 for k, v in times.items()}
    out = {
        "robots": ROBOTS,
        "units": MEMBERS * UNITS,
        "ms_per_step": {k: round(v, 4) for k, v in med.items()},
        "step_speedup": round(med["dense_step"] / med["sparse_step"], 2),
        "run_speedup": round(med["dense_run"] / med["sparse_run"], 2),
        "nonzero_fraction": float(np.count_nonzero(cases["sparse"].W) / cases["sparse"].W.size),
    }
    print(json.dumps(out))


if __name__ == "__main__":
    main()
