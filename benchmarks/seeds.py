"""Closed-loop figures over many random reservoirs, as the README's Results quote them.

argv: world (e1, e2 or a path), first seed, last seed, runs a drive (default: the world's
`rcnav reproduce` runs, 63 in E1 and 23 in E2; the README's E2 figures use 69), then any
`PATH=VALUE` to screen a variant, read as `rcnav reproduce --set` reads it (PATH a dotted path
into the configuration, or `memory_units=1600` (the memory reservoir resized, its connections a
unit kept), `hierarchy.memory.leak_rate=0.05`,
`loc_supervisor.goal_set=all`, which starts the unset localization supervisor from the
defaults).

Per seed: the defaults trained as `rcnav reproduce` trains them, then the development drive
(the seed tree's drive "development", with the oracle-rooms and kidnapping drives, as in the
report) and two held-out drives (drives "held-out" 1 and 2 of the seed's tree).
One JSON line a seed: "loc" (test drive current / previous), "dev", "held_out"
([completed, shortest, runs with a collision] a drive), "closed_loop_loc", "oracle",
"kidnapping" (the random protocol: [recovered, runs]), "kidnapping_paper", "train_s",
"total_s". Last line: JSON of the totals over the seeds, with the overrides and the whole
configuration driven ("config", seed and runs aside).
"""

import dataclasses
import json
import sys
import time
from functools import partial

import numpy as np

from rcnav.configio import parse_assignment
from rcnav.env.world import load_world
from rcnav.errors import ConfigError
from rcnav.experiment.closed_loop import closed_loop
from rcnav.experiment.config import ExperimentConfig, set_setting
from rcnav.experiment.evaluation import drive_protocol, drive_seed, evaluate
from rcnav.experiment.training import train
from rcnav.parallel import run_jobs

HELD_OUT = (1, 2)
#: each kidnapping protocol's key in a seed's line: [recovered, runs]
_KIDNAP_KEYS = {"random": "kidnapping", "paper": "kidnapping_paper"}


def _counts(summary: dict) -> list[int]:
    return [summary["completed"], summary["shortest_path"], summary["collisions"]]


def one_seed(world, seed: int, runs: int, base: ExperimentConfig | None = None) -> dict:
    """Train seed `seed` of `base` (default: the defaults) and drive it: the per-seed JSON
    record."""
    t = time.perf_counter()
    cfg = dataclasses.replace(base or ExperimentConfig(), seed=seed, nav_runs=runs)
    tr = train(world, cfg)
    train_s = time.perf_counter() - t
    rep, _ = evaluate(tr.model, cfg, tr.test_set, seed=seed)
    nav = rep["navigation"]
    protocol = drive_protocol(cfg)
    drives = [
        partial(closed_loop, tr.model, runs, seed=drive_seed(seed, "held-out", k), **protocol)
        for k in HELD_OUT
    ]
    held = [_counts(r.summary()) for r in run_jobs(drives)]
    loc = rep["localization"]
    return {
        "seed": seed,
        "runs": runs,
        "loc": [loc["current_accuracy"], loc["previous_accuracy"]],
        "dev": _counts(nav),
        "held_out": held,
        "closed_loop_loc": nav["closed_loop_localization"]["current_accuracy"],
        "oracle": _counts(rep["navigation_oracle_rooms"]),
        **{
            key: [k["recovered"], k["runs"]]
            for protocol, k in rep.get("kidnapping", {}).items()
            for key in [_KIDNAP_KEYS[protocol]]
        },
        "train_s": round(train_s, 1),
        "total_s": round(time.perf_counter() - t, 1),
    }


def totals(rows: list[dict]) -> dict:
    """Sums over the seeds' records (completed, shortest, runs with a collision)."""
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
        "oracle_completed": sum(r["oracle"][0] for r in rows),
        **{
            key: [sum(r[key][0] for r in rows), sum(r[key][1] for r in rows)]
            for key in _KIDNAP_KEYS.values()
            if all(key in r for r in rows)
        },
        "loc_mean": np.mean([r["loc"] for r in rows], axis=0).round(4).tolist(),
        "closed_loop_loc_mean": round(float(np.mean([r["closed_loop_loc"] for r in rows])), 4),
        "total_s": round(sum(r["total_s"] for r in rows), 1),
    }


def configured(args: list[str]) -> tuple[ExperimentConfig, dict]:
    """`PATH=VALUE` arguments, parsed as `rcnav reproduce --set` parses them -> the defaults
    with those fields set, and the overrides as a dict of their texts."""
    cfg, out = ExperimentConfig(), {}
    for arg in args:
        try:
            name, text = parse_assignment(arg)
            if name.split(".")[0] in ("seed", "nav_runs"):
                raise ConfigError(f"{name}: set by the script's arguments")
            cfg = set_setting(cfg, name, text, source="seeds.py")
        except ConfigError as e:  # refused before any work
            sys.exit(f"seeds.py: {arg!r}: {e}")
        try:
            out[name] = json.loads(text)
        except json.JSONDecodeError:
            out[name] = text
    return cfg, out


def main() -> None:
    if len(sys.argv) < 4:
        sys.exit("usage: seeds.py WORLD FIRST_SEED LAST_SEED [RUNS] [FIELD=VALUE ...]")
    world = load_world(sys.argv[1])
    first, last = int(sys.argv[2]), int(sys.argv[3])
    rest = sys.argv[4:]
    runs = int(rest.pop(0)) if rest and "=" not in rest[0] else None
    base, overrides = configured(rest)
    if runs is None:
        runs = base.resolve(world).nav_runs
    rows = []
    for seed in range(first, last + 1):
        rows.append(one_seed(world, seed, runs, base))
        print(json.dumps(rows[-1]), flush=True)
    print(json.dumps({"world": world.name, **overrides, **totals(rows), "config": base.to_dict()}))


if __name__ == "__main__":
    main()
