"""Ablations: named variants of the experiment, each trained and evaluated beside the defaults."""

from __future__ import annotations

import dataclasses
import math
import time
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from rcnav.env.world import World
from rcnav.experiment.config import ExperimentConfig
from rcnav.experiment.evaluation import evaluate
from rcnav.experiment.training import train
from rcnav.teacher.recording import PAPER_SIZES


def _abl_hierarchy(cfg: ExperimentConfig, part: str, **kw: Any) -> ExperimentConfig:
    h = cfg.hierarchy
    return dataclasses.replace(
        cfg, hierarchy=dataclasses.replace(h, **{part: dataclasses.replace(getattr(h, part), **kw)})
    )


def _abl_supervisors(cfg: ExperimentConfig, **kw: Any) -> ExperimentConfig:
    loc = cfg.loc_supervisor
    return dataclasses.replace(
        cfg,
        supervisor=dataclasses.replace(cfg.supervisor, **kw),
        loc_supervisor=None if loc is None else dataclasses.replace(loc, **kw),
    )


#: Variants measured against the defaults by `run_ablations` (`reproduce(..., ablations=...)`).
ABLATIONS: dict[str, tuple[str, Callable[[ExperimentConfig], ExperimentConfig]]] = {
    "no_noise_injection": (
        "demonstrations without perturbation bursts",
        lambda c: dataclasses.replace(c, perturb=False),
    ),
    "loc_standard_leak_form": (
        "localization in the standard leaky form (input scaling 10)",
        lambda c: _abl_hierarchy(c, "loc", leak_form="standard", input_scaling=10.0),
    ),
    "no_room_trace": (
        "navigation without the previous-room trace (the paper's inputs; default leak 0.05)",
        lambda c: dataclasses.replace(
            c, hierarchy=dataclasses.replace(c.hierarchy, room_trace_leak=0.0)
        ),
    ),
    "no_previous_room": (
        "navigation without the previous-room input (and so without its trace); the "
        "localization module still predicts it",
        lambda c: dataclasses.replace(
            c,
            hierarchy=dataclasses.replace(
                c.hierarchy, previous_room_input=False, room_trace_leak=0.0
            ),
        ),
    ),
    "no_nav_memory": (
        "the paper's single navigation reservoir (no slower memory reservoir beside it)",
        lambda c: dataclasses.replace(c, hierarchy=dataclasses.replace(c.hierarchy, memory=None)),
    ),
    "dense_nav_memory": (
        "the memory reservoir with a dense W (default: about 40 connections a unit)",
        lambda c: _abl_hierarchy(c, "memory", connectivity=1.0),
    ),
    "large_nav_memory": (
        "the memory reservoir of 1600 units, about 40 connections a unit (default 800)",
        lambda c: dataclasses.replace(c, hierarchy=c.hierarchy.with_memory_units(1600)),
    ),
    "nav_spectral_radius_0.98": (
        "navigation reservoir at the paper's spectral radius 0.98 (default 0.5)",
        lambda c: _abl_hierarchy(c, "nav", spectral_radius=0.98),
    ),
    "nav_ridge_1e-4": (
        "navigation readout with ridge 1e-4 (default 10 per 100,000 samples)",
        lambda c: _abl_hierarchy(c, "nav", ridge=1e-4),
    ),
    "interior_goal_switch": (
        "supervisors drawing the next goal at a random interior point of the goal room "
        "(default: 150 steps into the goal room, as the evaluation does)",
        lambda c: _abl_supervisors(c, goal_dwell_steps=0),
    ),
    "loc_interior_goal_switch": (
        "localization data and test drives from a supervisor drawing the next goal at a random "
        "interior point of the goal room (the navigation data's: 150 steps into it)",
        lambda c: dataclasses.replace(
            c,
            loc_supervisor=dataclasses.replace(
                c.loc_supervisor or c.supervisor, goal_dwell_steps=0
            ),
        ),
    ),
    "shorter_turn_back": (
        "supervisors turning back the shorter way, left or right (default: always left beyond "
        "2.6 rad)",
        lambda c: _abl_supervisors(c, turn_back_angle=math.pi),
    ),
    "avoid_gain_250": (
        "supervisors with the weaker Braitenberg term of earlier versions (avoid_gain 250, "
        "default 400)",
        lambda c: _abl_supervisors(c, avoid_gain=250.0),
    ),
    "loc_table_i_size": (
        "Table I's localization reservoir of 400 units on the paper's 500,000 samples (default: "
        "1000 units on 1,000,000)",
        lambda c: dataclasses.replace(
            _abl_hierarchy(c, "loc", n_units=400), loc_samples=PAPER_SIZES["loc_train"]
        ),
    ),
    "one_nav_member": (
        "one navigation draw (default: the mean of two in worlds of more than 6 routes between "
        "goal rooms, as E2; E1 has one either way)",
        lambda c: dataclasses.replace(c, nav_members=1),
    ),
    "shared_nav_data": (
        "every navigation member trained on the first navigation recording (default: each "
        "member after the first on a recording of its own)",
        lambda c: dataclasses.replace(c, member_nav_data=False),
    ),
    "float32_reservoirs": (
        "every reservoir (localization, navigation, memory) in float32, `--dtype float32` "
        "(default float64)",
        lambda c: dataclasses.replace(c, hierarchy=c.hierarchy.with_dtype("float32")),
    ),
    "paper_nav_samples": (
        "the paper's 100,000 navigation samples in every world (default: 100 per cm of the "
        "routes, E2 380,000)",
        lambda c: dataclasses.replace(c, nav_samples=PAPER_SIZES["nav_train"]),
    ),
    "no_start_drives": (
        "no short drives from fresh starts in the navigation data (default 30,000 samples)",
        lambda c: dataclasses.replace(c, start_samples=0),
    ),
    "no_recovery_round": (
        "no recovery round (default: one of 30,000 samples a route, E1 180,000, E2 360,000, "
        "from 16 robots, and in E2 a second of the same size; after a supervisor warm-up the "
        "controller drives for 50-300 steps, masked out, then the supervisor for 100-400)",
        lambda c: dataclasses.replace(c, recovery_rounds=0),
    ),
    "one_recovery_round": (
        "one recovery round in every world, the previous default (default: two in worlds of "
        "more than 6 routes, as E2, the second as large as the first, on the controller "
        "refitted after the first; one in the others, as E1)",
        lambda c: dataclasses.replace(c, recovery_rounds=1),
    ),
    "two_recovery_rounds": (
        "two recovery rounds in every world (default: two in worlds of more than 6 routes, as "
        "E2, one in the others, as E1)",
        lambda c: dataclasses.replace(c, recovery_rounds=2),
    ),
    "later_recovery_180k": (
        "each recovery round after the first of 180,000 samples, the previous default in E2 "
        "(default: as large as the first, E2 360,000)",
        lambda c: dataclasses.replace(c, later_recovery_samples=180_000),
    ),
    "controller_warmup": (
        "evaluation only: the controller drives the closed-loop warm-up segments too (default: "
        "the supervisor, the controller listening)",
        lambda c: dataclasses.replace(c, warmup="controller"),
    ),
}


def ablation_row(rep: dict[str, Any]) -> dict[str, Any]:
    """The figures of one seed's report that the ablation table compares."""
    nav, loc = rep["navigation"], rep["localization"]
    return {
        "seed": rep.get("seed"),
        "localization_current": loc["current_accuracy"],
        "localization_previous": loc["previous_accuracy"],
        "runs": nav["runs"],
        "completed": nav["completed"],
        "shortest_path": nav["shortest_path"],
        "collisions": nav["collisions"],
        "closed_loop_localization": nav["closed_loop_localization"]["current_accuracy"],
    }


def run_ablations(
    world: World,
    cfg: ExperimentConfig,
    names: Sequence[str],
    n_seeds: int = 1,
    progress: bool = False,
    baseline: list[dict[str, Any]] | None = None,
    workers: int | None = None,
) -> list[dict[str, Any]]:
    """Train and evaluate the ABLATIONS variants `names` on seeds cfg.seed .. cfg.seed + n - 1.

    Each row holds the per-seed figures and their totals; given the defaults' per-seed rows
    (`baseline`, same seeds), also the change in shortest paths and how many seeds got better.
    """
    rows = []
    for name in names:
        desc, change = ABLATIONS[name]
        per_seed, t = [], time.perf_counter()
        for k in range(n_seeds):
            vcfg = dataclasses.replace(change(cfg), seed=cfg.seed + k, kidnap_runs=0, oracle=False)
            tr = train(world, vcfg, progress=progress, workers=workers)
            rep, _ = evaluate(
                tr.model, vcfg, tr.test_set, progress=progress, seed=vcfg.seed, workers=workers
            )
            per_seed.append(ablation_row({**rep, "seed": vcfg.seed}))
        row: dict[str, Any] = {
            "name": name,
            "description": desc,
            **ablation_totals(per_seed),
            "per_seed": per_seed,
            "wall_s": time.perf_counter() - t,
        }
        if baseline is not None:
            row.update(ablation_changes(per_seed, baseline))
        rows.append(row)
    return rows


def ablation_changes(
    per_seed: Sequence[dict[str, Any]], baseline: Sequence[dict[str, Any]]
) -> dict[str, Any]:
    """A variant's per-seed rows against the defaults' on the same seeds, seed by seed.

    Shortest paths: the total change, its mean a seed with the standard error of that mean
    (sample standard deviation / sqrt(n); None for one seed), the seeds better and worse, and the
    two-sided sign test p of better against worse (ties left out); completions: the total change.
    """
    if len(per_seed) != len(baseline):
        raise ValueError(
            f"ablation_changes: {len(per_seed)} seeds against {len(baseline)} in the baseline"
        )
    pairs = list(zip(per_seed, baseline, strict=True))
    d = [v["shortest_path"] - b["shortest_path"] for v, b in pairs]
    n = len(d)
    better, worse = sum(x > 0 for x in d), sum(x < 0 for x in d)
    out: dict[str, Any] = {
        "shortest_path_change": sum(d),
        "shortest_path_change_mean": float(np.mean(d)) if n else 0.0,
        "shortest_path_change_se": float(np.std(d, ddof=1) / np.sqrt(n)) if n > 1 else None,
        "seeds_better": better,
        "seeds_worse": worse,
        "sign_test_p": sign_test_p(better, worse),
    }
    if all("completed" in r for r in (*per_seed, *baseline)):
        out["completed_change"] = sum(v["completed"] - b["completed"] for v, b in pairs)
    return out


def sign_test_p(better: int, worse: int) -> float:
    """Two-sided exact sign test: P(a split at least this uneven | each way 1 / 2); 1 if none."""
    n, k = better + worse, min(better, worse)
    if n == 0:
        return 1.0
    tail = sum(math.comb(n, i) for i in range(k + 1)) / 2**n
    return min(1.0, 2.0 * tail)


def ablation_totals(per_seed: list[dict[str, Any]]) -> dict[str, Any]:
    """Counts summed and accuracies averaged over seeds."""
    out: dict[str, Any] = {
        k: sum(r[k] for r in per_seed) for k in ("runs", "completed", "shortest_path", "collisions")
    }
    for k in ("localization_current", "localization_previous", "closed_loop_localization"):
        out[k] = float(np.mean([r[k] for r in per_seed]))
    return out
