"""One (seed, configuration) cell of a multi-seed screen: train, then drive, as one JSON record.

A cell trains the configuration at one seed as `rcnav reproduce` does, then drives the model on
the development drive (with its oracle-rooms and kidnapping twins, as in the report) and on the
two held-out drives of the seed's tree. Its record is what `benchmarks/records/` hold, a line a
seed: "loc" (test drive: current, previous room), "dev" and "held_out" ([completed, shortest,
runs with a collision] a drive), "closed_loop_loc", "oracle" (where the configuration drives
it), "kidnapping" (the random
protocol: [recovered, runs]), "kidnapping_paper", "train_s", "total_s".
"""

from __future__ import annotations

import dataclasses
import time
from functools import partial
from typing import Any

import numpy as np

from rcnav.env.world import World
from rcnav.experiment.closed_loop import closed_loop
from rcnav.experiment.config import ExperimentConfig
from rcnav.experiment.evaluation import drive_protocol, drive_seed, evaluate
from rcnav.experiment.training import train
from rcnav.parallel import run_jobs

#: the held-out drives of a seed's tree: drive_seed(seed, "held-out", k)
HELD_OUT = (1, 2)
#: each kidnapping protocol's key in a record: [recovered, runs]
KIDNAP_KEYS = {"random": "kidnapping", "paper": "kidnapping_paper"}
#: a record's keys that measure time (they differ between two runs of the same cell)
TIMING_KEYS = ("train_s", "total_s")


def _counts(summary: dict) -> list[int]:
    return [summary["completed"], summary["shortest_path"], summary["collisions"]]


def run_cell(
    world: World,
    cfg: ExperimentConfig,
    seed: int,
    runs: int,
    workers: int | None = None,
) -> dict[str, Any]:
    """Train `cfg` at `seed` and drive it `runs` runs a drive: the cell's record.

    `workers`: processes for its recordings and drives (the record does not depend on it).
    """
    t = time.perf_counter()
    cfg = dataclasses.replace(cfg, seed=seed, nav_runs=runs)
    tr = train(world, cfg, workers=workers)
    train_s = time.perf_counter() - t
    rep, _ = evaluate(tr.model, cfg, tr.test_set, seed=seed, workers=workers)
    nav = rep["navigation"]
    protocol = drive_protocol(cfg)
    drives = [
        partial(closed_loop, tr.model, runs, seed=drive_seed(seed, "held-out", k), **protocol)
        for k in HELD_OUT
    ]
    held = [_counts(r.summary()) for r in run_jobs(drives, workers)]
    loc = rep["localization"]
    return {
        "seed": seed,
        "runs": runs,
        "loc": [loc["current_accuracy"], loc["previous_accuracy"]],
        "dev": _counts(nav),
        "held_out": held,
        "closed_loop_loc": nav["closed_loop_localization"]["current_accuracy"],
        **(
            {"oracle": _counts(rep["navigation_oracle_rooms"])}
            if "navigation_oracle_rooms" in rep
            else {}
        ),
        **{
            KIDNAP_KEYS[protocol]: [k["recovered"], k["runs"]]
            for protocol, k in rep.get("kidnapping", {}).items()
        },
        "train_s": round(train_s, 1),
        "total_s": round(time.perf_counter() - t, 1),
    }


def totals(rows: list[dict]) -> dict[str, Any]:
    """Sums over cell records (completed, shortest, runs with a collision), seeds in order."""
    runs = sum(r["runs"] for r in rows)
    dev = np.sum([r["dev"] for r in rows], axis=0).tolist()
    held = np.sum([h for r in rows for h in r["held_out"]], axis=0).tolist()
    return {
        "seeds": [r["seed"] for r in rows],
        "dev": {"runs": runs, "completed": dev[0], "shortest": dev[1], "collisions": dev[2]},
        "held_out": {
            "runs": runs * len(HELD_OUT),
            "completed": held[0],
            "shortest": held[1],
            "collisions": held[2],
        },
        "seeds_all_held_out_completed": sum(
            all(h[0] == r["runs"] for h in r["held_out"]) for r in rows
        ),
        **(
            {"oracle_completed": sum(r["oracle"][0] for r in rows)}
            if all("oracle" in r for r in rows)
            else {}
        ),
        **{
            key: [sum(r[key][0] for r in rows), sum(r[key][1] for r in rows)]
            for key in KIDNAP_KEYS.values()
            if all(key in r for r in rows)
        },
        "loc_mean": np.mean([r["loc"] for r in rows], axis=0).round(4).tolist(),
        "closed_loop_loc_mean": round(float(np.mean([r["closed_loop_loc"] for r in rows])), 4),
        "total_s": round(sum(r["total_s"] for r in rows), 1),
    }
