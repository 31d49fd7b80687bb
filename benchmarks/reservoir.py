"""Reservoir.run throughput: 400 units, 8 inputs; one sequence and a batch of 64; vs reservoirpy.

Single-threaded (thread variables are set before numpy is imported). Each case is repeated (rounds
interleave all cases) and the median time is used; batch cases report sequence-steps per second.
Before each timed call an array of the size of its output is allocated, touched and freed, untimed,
so that the kernel's page allocation (huge-page compaction can take over a second per GB on a busy
machine) is not charged to whichever case happens to allocate first. reservoirpy (if installed) runs
the "standard" form on the same W, W_in and bias, in float64 (its only state dtype), and each of
our cases is compared with it (single cases with its single-sequence run, batch cases with its run
on a stack of sequences). The `floor_*` cases time only the BLAS product of every step (x W^T for
one sequence, the (B, N) x (N, N) GEMM for the batch) with nothing else: the speed no update of
this size can pass with this BLAS. The last line printed is a JSON object.

Usage: python benchmarks/reservoir.py [--steps 50000] [--batch 64] [--batch-steps 5000]
"""

import os

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ[_var] = "1"

import argparse  # noqa: E402
import json  # noqa: E402
import statistics  # noqa: E402
import time  # noqa: E402
from collections.abc import Callable  # noqa: E402

import numpy as np  # noqa: E402

from rcnav.esn.reservoir import Reservoir, ReservoirConfig  # noqa: E402

N_UNITS, N_INPUTS, LEAK = 400, 8, 0.3


def prefault(n_bytes: int) -> None:
    """Allocate, touch and free n_bytes, so the next allocation of that size finds free pages."""
    a = np.ones(max(n_bytes // 8, 1))
    del a


def time_cases(
    cases: dict[str, tuple[Callable[[], object], int, int]], repeats: int
) -> dict[str, float]:
    """{name: (fn, work, output bytes)} -> {name: work / median seconds}, rounds interleaved."""
    times: dict[str, list[float]] = {name: [] for name in cases}
    for _ in range(repeats):
        for name, (fn, _work, n_bytes) in cases.items():
            prefault(n_bytes)
            t0 = time.perf_counter()
            fn()
            times[name].append(time.perf_counter() - t0)
    return {name: work / statistics.median(times[name]) for name, (_f, work, _b) in cases.items()}


def main() -> None:
    """Run every case and print a table, then the JSON summary line."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=50_000, help="single-sequence length")
    ap.add_argument("--batch", type=int, default=64, help="sequences in the batch cases")
    ap.add_argument("--batch-steps", type=int, default=5_000, help="length of each batch sequence")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--rpy-batch", type=int, default=8, help="sequences for reservoirpy's batch")
    args = ap.parse_args()

    rng = np.random.default_rng(0)
    U1 = rng.uniform(-1, 1, (args.steps, N_INPUTS))
    UB = rng.uniform(-1, 1, (args.batch, args.batch_steps, N_INPUTS))
    cases: dict[str, tuple[Callable[[], object], int, int]] = {}
    kinds: dict[str, str] = {}
    reference = None
    for dtype in ("float64", "float32"):
        for form in ("standard", "paper"):
            cfg = ReservoirConfig(
                n_inputs=N_INPUTS,
                n_units=N_UNITS,
                leak_rate=LEAK,
                input_density=0.5,
                bias_scaling=0.2,
                leak_form=form,
                dtype=dtype,
                seed=1,
            )
            res = Reservoir(cfg)
            if dtype == "float64" and form == "standard":
                reference = res
            u1, ub = U1.astype(dtype), UB.astype(dtype)
            res.run(u1[:100])  # warm-up (and numba compilation)
            res.run(ub[:, :10])
            size = np.dtype(dtype).itemsize * N_UNITS
            single = (lambda r=res, u=u1: r.run(u), args.steps, args.steps * size)
            cases[f"single_{dtype}_{form}"] = single
            kinds[f"single_{dtype}_{form}"] = "single"
            work = args.batch * args.batch_steps
            batch = (lambda r=res, u=ub: r.run(u), work, work * size)
            cases[f"batch{args.batch}_{dtype}_{form}"] = batch
            kinds[f"batch{args.batch}_{dtype}_{form}"] = "batch"

    # The floor: the bare BLAS product of each step (W x, or the batch GEMM) and nothing else.
    # No reservoir update of this shape can run faster than its own matrix product.
    def floor(x: np.ndarray, W: np.ndarray, n: int) -> None:
        o = np.empty_like(x)
        for _ in range(n):
            np.dot(x, W, out=o)

    W64 = reference.W if reference is not None else rng.standard_normal((N_UNITS, N_UNITS))
    for dtype in ("float64", "float32"):
        Wt = np.ascontiguousarray(np.asarray(W64).T, dtype=dtype)
        x1, xb = np.ones((1, N_UNITS), dtype), np.ones((args.batch, N_UNITS), dtype)
        name = f"floor_single_{dtype}_matvec"
        cases[name] = (lambda x=x1, W=Wt: floor(x, W, args.steps), args.steps, 0)
        kinds[name] = "single"
        name = f"floor_batch{args.batch}_{dtype}_gemm"
        work = args.batch * args.batch_steps
        cases[name] = (lambda x=xb, W=Wt: floor(x, W, args.batch_steps), work, 0)
        kinds[name] = "batch"

    check: dict[str, float] = {}
    rp_single = rp_batch = ""
    try:
        from reservoirpy.nodes import Reservoir as RpyReservoir
    except ImportError:
        RpyReservoir = None
    if RpyReservoir is not None and reference is not None:
        W, Win, b = (np.array(a) for a in (reference.W, reference.W_in, reference.bias))

        def rpy_run(U: np.ndarray) -> np.ndarray:
            node = RpyReservoir(W=W, Win=Win, bias=b, lr=LEAK)
            return node.run(U)

        diff = np.abs(rpy_run(U1[:2000]) - reference.run(U1[:2000])).max()
        check["max_abs_diff_vs_rcnav_standard"] = float(diff)
        rp_single, rp_batch = (
            "reservoirpy_single_float64",
            f"reservoirpy_batch{args.rpy_batch}_float64",
        )
        UR = UB[: args.rpy_batch]
        work = args.rpy_batch * args.batch_steps
        cases[rp_single] = (lambda: rpy_run(U1), args.steps, args.steps * 8 * N_UNITS)
        cases[rp_batch] = (lambda: rpy_run(UR), work, work * 8 * N_UNITS)

    steps_per_s = time_cases(cases, args.repeats)
    ratio: dict[str, float] = {}
    if rp_single:
        for name, kind in kinds.items():
            base = steps_per_s[rp_single if kind == "single" else rp_batch]
            ratio[name] = steps_per_s[name] / base

    print(f"{'case':36s} {'steps/s':>12s} {'x reservoirpy':>14s}")
    for name, v in steps_per_s.items():
        r = f"{ratio[name]:14.2f}" if name in ratio else ""
        print(f"{name:36s} {v:12,.0f} {r}")
    summary = {
        "n_units": N_UNITS,
        "n_inputs": N_INPUTS,
        "steps": args.steps,
        "batch": args.batch,
        "batch_steps": args.batch_steps,
        "repeats": args.repeats,
        "steps_per_s": {k: round(v) for k, v in steps_per_s.items()},
        "ratio_vs_reservoirpy": {k: round(v, 2) for k, v in ratio.items()},
        **check,
    }
    print(json.dumps(summary))


if __name__ == "__main__":
    main()
