"""A trained model's evaluation: localization, closed-loop drives, oracle rooms, kidnapping."""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Callable
from functools import partial
from typing import Any

from rcnav.env.world import World
from rcnav.experiment.closed_loop import (
    ClosedLoopResult,
    closed_loop,
    localization_accuracy,
    wrong_doorways,
)
from rcnav.experiment.config import ExperimentConfig
from rcnav.parallel import job_lines, run_jobs, thread_map
from rcnav.progress import note
from rcnav.rchc.model import RCHC
from rcnav.seeds import SeedTree
from rcnav.teacher.recording import Dataset


def drive_protocol(cfg: ExperimentConfig) -> dict[str, Any]:
    """The `closed_loop` arguments that `cfg` sets for every drive: who warms up, and how."""
    return {"warmup": cfg.warmup, "supervisor": cfg.supervisor}


def _timed(fn: Callable[..., Any], **kw: Any) -> tuple[Any, float]:
    """(fn(**kw), seconds it took)."""
    t = time.perf_counter()
    return fn(**kw), time.perf_counter() - t


def drive_seed(seed: int, name: str, k: int | str | None = None) -> SeedTree:
    """The node of experiment seed `seed`'s tree that closed-loop drive `name` (k) draws from:
    "development" (the report's navigation and its oracle-rooms twin), "kidnapping" (the random
    protocol; "kidnapping", "paper" the paper's), "any-start", "held-out" (1, 2)."""
    node = SeedTree(seed).child("drive", name)
    return node if k is None else node.child(k)


def kidnap_seed(seed: int, protocol: str) -> SeedTree:
    """The node a kidnapping drive of `protocol` draws from (`drive_seed`)."""
    return drive_seed(seed, "kidnapping", None if protocol == "random" else protocol)


def oracle_drive(model: RCHC, n_runs: int, seed: int | SeedTree, **kw: Any) -> ClosedLoopResult:
    """The oracle ablation's drive: the true rooms as the navigation's input."""
    return closed_loop(model, n_runs, seed=seed, oracle=True, desc="eval: oracle rooms", **kw)


def _drive_summary(res: ClosedLoopResult, world: World) -> dict[str, Any]:
    """A drive's counts for the report, with the doorways by which its runs went wrong."""
    return {**res.summary(), "wrong_doorways": wrong_doorways(world, res.runs)}


def any_start_summary(res: ClosedLoopResult) -> dict[str, Any]:
    """The drive from any room: its counts, per route and per start room."""
    s = res.summary()
    per_start: dict[str, dict[str, int]] = {}
    for r in sorted(res.runs, key=lambda r: r.start_room):
        d = per_start.setdefault(str(r.start_room), {"runs": 0, "completed": 0, "shortest": 0})
        d["runs"] += 1
        d["completed"] += int(r.completed)
        d["shortest"] += int(r.completed and r.shortest)
    keep = ("runs", "completed", "shortest_path", "runs_with_collision", "per_route")
    return {**{k: s[k] for k in keep}, "per_start": per_start}


def evaluate(
    model: RCHC,
    cfg: ExperimentConfig,
    test_set: Dataset | None = None,
    progress: bool = False,
    seed: int = 0,
    perturbed_test_set: Dataset | None = None,
    workers: int | None = None,
    keep_trace: bool = False,
) -> tuple[dict[str, Any], dict[str, Any]]:
    """Localization accuracy, closed-loop navigation, oracle ablation and kidnapping.

    The three closed-loop evaluations run on up to `workers` processes at once (default: one
    per available core); the results do not depend on the number.

    Localization is scored on `test_set` and, if given, also on `perturbed_test_set` (a drive
    with perturbation bursts, reported as `localization_perturbed`).

    The oracle ablation drives with the true rooms as the navigation's input.

    `keep_trace`: the navigation drive keeps every step (`ClosedLoopResult.run_record`).

    Returns (report dict, raw results for figures).
    """
    world = model.world
    out: dict[str, Any] = {}
    raw: dict[str, Any] = {}
    timings: dict[str, float] = {}
    if test_set is not None:
        t = time.perf_counter()
        note("eval: localization on the test drives", progress)
        sets = [test_set] if perturbed_test_set is None else [test_set, perturbed_test_set]
        acc, *acc_p = thread_map(partial(localization_accuracy, model), sets)
        raw["loc_trace"] = acc.pop("trace")
        out["localization"] = acc
        if acc_p:
            acc_p[0].pop("trace")
            out["localization_perturbed"] = acc_p[0]
        timings["eval_localization"] = time.perf_counter() - t
    # the drives are independent (own seeds, own copy of the model in a worker): any number of
    # workers gives the same results
    cfg = cfg.resolve(world)
    n_runs = cfg.nav_runs
    drives: dict[str, Callable[..., ClosedLoopResult]] = {}
    for protocol in cfg.kidnap_protocols if cfg.kidnap_runs else ():
        # first: their runs are the longest (a goal reached, the kidnap, another goal), so the
        # others can share the second worker meanwhile
        drives[f"kidnapping {protocol}"] = partial(
            closed_loop,
            model,
            cfg.kidnap_runs,
            seed=kidnap_seed(seed, protocol),
            kidnap=True,
            kidnap_to=protocol,
            desc=f"eval: kidnapping, {protocol}",
            **drive_protocol(cfg),
        )
    drives["navigation"] = partial(
        closed_loop,
        model,
        n_runs,
        seed=drive_seed(seed, "development"),
        desc="eval: navigation",
        keep_trace=keep_trace,
        **drive_protocol(cfg),
    )
    if cfg.any_start_runs:
        drives["any start"] = partial(
            closed_loop,
            model,
            cfg.any_start_runs,
            seed=drive_seed(seed, "any-start"),
            any_start=True,
            desc="eval: navigation from any room",
            **drive_protocol(cfg),
        )
    if cfg.oracle:
        drives["oracle"] = partial(
            oracle_drive,
            model,
            n_runs,
            drive_seed(seed, "development"),
            **drive_protocol(cfg),
        )
    t = time.perf_counter()
    jobs = [
        partial(_timed, fn, progress=progress, bar_position=line)
        for fn, line in zip(drives.values(), job_lines(len(drives), workers), strict=True)
    ]
    results = dict(zip(drives, run_jobs(jobs, workers), strict=True))
    timings["eval_drives_wall"] = time.perf_counter() - t
    nav, timings["eval_navigation"] = results["navigation"]
    out["navigation"] = _drive_summary(nav, model.world)
    out["navigation"]["runs_detail"] = [dataclasses.asdict(r) for r in nav.runs]
    raw["navigation"] = nav
    if "oracle" in results:
        orc, timings["eval_oracle"] = results["oracle"]
        out["navigation_oracle_rooms"] = _drive_summary(orc, model.world)
        del out["navigation_oracle_rooms"]["closed_loop_localization"]
    if "any start" in results:
        anyr, timings["eval_navigation_any_start"] = results["any start"]
        out["navigation_any_start"] = any_start_summary(anyr)
    for protocol in cfg.kidnap_protocols if cfg.kidnap_runs else ():
        kid, timings[f"eval_kidnapping_{protocol}"] = results[f"kidnapping {protocol}"]
        out.setdefault("kidnapping", {})[protocol] = {
            **kid.kidnapping_summary(),
            "runs_detail": [dataclasses.asdict(r) for r in kid.runs],
        }
        raw.setdefault("kidnapping", {})[protocol] = kid
    out["timings"] = timings
    return out, raw
