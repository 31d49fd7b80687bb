"""How `rcnav sweep` scales: cells per hour with 1 and 2 workers, local processes and Ray.

Usage: python benchmarks/sweep.py [WORLD] [CELLS] [REPEATS]  (default e1, 4, 2; medians over
the repeats, the cases taken in turns). The cells are `--quick`
cells (seeds 0 to CELLS-1 of the quick configuration, its runs a drive), run after one warm-up
cell here; each (engine, workers) runs them from an empty folder (Ray's figures include starting
the instance and its workers). Also, for a model of a
cluster: Ray's start-up, the round trip of an empty task (its overhead per cell), and the median
cost of a full-size cell from the records in benchmarks/records (their "total_s", measured when
they were recorded). The records of every run must agree.
Last line: JSON {"world", "cells", "cells_per_hour": {"local/1", "local/2", "ray/1", "ray/2"},
"wall_s": {...}, "speedup": {"local", "ray"}, "ray_init_s", "ray_task_overhead_ms",
"record_cell_s": {"e1", "e2"}, "identical": bool}.
"""

import json
import statistics
import sys
import tempfile
import time
from pathlib import Path

from rcnav.env.world import load_world
from rcnav.experiment.cells import TIMING_KEYS, run_cell
from rcnav.experiment.config import ExperimentConfig
from rcnav.experiment.paired import json_lines
from rcnav.experiment.sweep import plan, run_sweep, variants

RECORDS = Path(__file__).resolve().parent / "records"


def _untimed(done: dict) -> str:
    rows = {k: {f: v for f, v in r.items() if f not in TIMING_KEYS} for k, r in done.items()}
    return json.dumps(rows, sort_keys=True)


def _ray_costs() -> tuple[float, float]:
    """Seconds to start a local Ray instance, and the median round trip (ms) of an empty task."""
    import ray

    t = time.perf_counter()
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
    init_s = time.perf_counter() - t
    noop = ray.remote(num_cpus=1)(lambda: None)
    ray.get(noop.remote())  # a worker started
    trips = []
    for _ in range(50):
        t = time.perf_counter()
        ray.get(noop.remote())
        trips.append(time.perf_counter() - t)
    ray.shutdown()
    return init_s, 1000 * statistics.median(trips)


def _record_cell_s() -> dict[str, float]:
    """Median "total_s" of a cell in each world's defaults record."""
    out = {}
    for path in sorted(RECORDS.glob("*_defaults_*.jsonl")):
        secs = [d["total_s"] for d in json_lines(path) if isinstance(d.get("seed"), int)]
        out[path.name.split("_")[0]] = statistics.median(secs)
    return out


def main() -> None:
    world = load_world(sys.argv[1] if len(sys.argv) > 1 else "e1")
    n = int(sys.argv[2]) if len(sys.argv) > 2 else 4
    repeats = int(sys.argv[3]) if len(sys.argv) > 3 else 2
    cfg = ExperimentConfig.quick()
    runs = cfg.resolve(world).nav_runs
    cells = plan(world, variants(cfg, []), list(range(n)), runs)
    run_cell(world, cfg, 0, runs)  # JIT warm-up
    times: dict[str, list[float]] = {}
    results = {}
    for _ in range(repeats):  # the cases in turns
        for engine in ("local", "ray"):
            for workers in (1, 2):
                with tempfile.TemporaryDirectory() as d:
                    t = time.perf_counter()
                    done = run_sweep(world, cells, Path(d), engine, workers, progress=False)
                    times.setdefault(f"{engine}/{workers}", []).append(time.perf_counter() - t)
                    results[f"{engine}/{workers}"] = _untimed(done)
    wall = {k: statistics.median(v) for k, v in times.items()}
    init_s, overhead_ms = _ray_costs()
    print(
        json.dumps(
            {
                "world": world.name,
                "cells": n,
                "repeats": repeats,
                "cells_per_hour": {k: round(3600 * n / v, 1) for k, v in wall.items()},
                "wall_s": {k: round(v, 1) for k, v in wall.items()},
                "speedup": {e: round(wall[f"{e}/1"] / wall[f"{e}/2"], 2) for e in ("local", "ray")},
                "ray_init_s": round(init_s, 2),
                "ray_task_overhead_ms": round(overhead_ms, 2),
                "record_cell_s": _record_cell_s(),
                "identical": len(set(results.values())) == 1,
            }
        )
    )


if __name__ == "__main__":
    main()
