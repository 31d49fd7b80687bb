"""Training: the recordings, the two stages, the recovery rounds and the navigation members."""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from functools import partial
from typing import Any

import numpy as np

from rcnav.env.world import World
from rcnav.experiment.config import HANDOVER_WARMUP, ExperimentConfig
from rcnav.parallel import background_job, job_lines, run_jobs
from rcnav.progress import note
from rcnav.rchc.controller import Controller
from rcnav.rchc.model import RCHC
from rcnav.teacher.recording import Dataset, record
from rcnav.teacher.supervisor import SupervisorConfig


class ControllerDriver:
    """Adapter: the RC-HC controller as a `record` driver (DAgger and recovery rounds).

    With `handover` (c_lo, c_hi, s_lo, s_hi) and `seed` each robot alternates between the
    controller driving for U[c_lo, c_hi] steps and the supervisor for U[s_lo, s_hi] steps
    (NaN rows), the supervisor first for `HANDOVER_WARMUP` (1,000-2,000) steps; the controller
    runs every step, so its reservoirs follow the whole drive.
    """

    name = "rc-hc"

    def __init__(
        self,
        model: RCHC,
        n_robots: int,
        handover: tuple[int, int, int, int] | None = None,
        seed: int = 0,
        keep_features: bool = False,
    ):
        self.ctrl = Controller(model, n_robots, keep_features=keep_features)
        self.handover = handover
        if handover is not None:
            self.name = "rc-hc+supervisor"
            self.rng = np.random.default_rng(seed)
            self.driving = np.zeros(n_robots, dtype=bool)
            self.left = self.rng.integers(HANDOVER_WARMUP[0], HANDOVER_WARMUP[1] + 1, n_robots)

    def __call__(self, readings: np.ndarray, goal: np.ndarray, sim_state: Any) -> np.ndarray:
        cmd = self.ctrl.act(readings, goal)
        if self.handover is None:
            return cmd
        out = np.where(self.driving[:, None], cmd, np.nan)
        self.left -= 1
        switch = self.left <= 0
        if switch.any():
            self.driving[switch] = ~self.driving[switch]
            c_lo, c_hi, s_lo, s_hi = self.handover
            n = int(switch.sum())
            self.left[switch] = np.where(
                self.driving[switch],
                self.rng.integers(c_lo, c_hi + 1, n),
                self.rng.integers(s_lo, s_hi + 1, n),
            )
        return out


@dataclass
class TrainResult:
    """A trained model, the datasets it saw and the stage timings (s)."""

    model: RCHC
    loc_sets: list[Dataset]
    nav_sets: list[Dataset]
    test_set: Dataset
    timings: dict[str, float]
    test_set_perturbed: Dataset | None = None
    config: ExperimentConfig | None = None
    """The resolved configuration the model was trained with."""
    member_nav_sets: list[list[Dataset]] | None = None
    """Each navigation member's datasets (its base data and its rounds); None: one member."""


@dataclass(frozen=True)
class _Recording:
    """One supervisor recording of `train`'s plan."""

    samples: int
    robots: int
    seed: int
    perturb: bool
    desc: str
    supervisor: SupervisorConfig


def _recording_plan(cfg: ExperimentConfig, seeds: dict[str, int]) -> list[_Recording]:
    """The supervisor recordings of a training, in order: localization, navigation, the two test
    drives, the fresh starts (if any), then each further navigation member's own data."""
    sup, loc_sup = cfg.supervisor, cfg.loc_supervisor
    nav_robots = cfg.nav_robots or cfg.robots
    # few long test sequences, as in the paper's single 50,000-step test drive
    test_robots = int(np.clip(cfg.test_samples // 12_500, 1, cfg.robots))
    plan = [
        _Recording(
            cfg.loc_samples, cfg.robots, seeds["loc"], cfg.perturb, "data: localization", loc_sup
        ),
        _Recording(cfg.nav_samples, nav_robots, seeds["nav"], cfg.perturb, "data: navigation", sup),
        _Recording(cfg.test_samples, test_robots, seeds["test"], False, "data: test", loc_sup),
        _Recording(
            cfg.test_samples, test_robots, seeds["test_p"], True, "data: test, perturbed", loc_sup
        ),
    ]
    if cfg.start_samples:
        # short sequences from random poses in goal rooms, facing any way
        plan.append(
            _Recording(
                cfg.start_samples, cfg.robots, seeds["start"], False, "data: fresh starts", sup
            )
        )
    own = cfg.nav_members - 1 if cfg.member_nav_data else 0
    plan += [
        _Recording(
            cfg.nav_samples,
            nav_robots,
            member_nav_seed(seeds["nav"], k),
            cfg.perturb,
            f"data: navigation, member {k}",
            sup,
        )
        for k in range(1, own + 1)
    ]
    return plan


def _seeds(seed: int) -> dict[str, int]:
    """The training's seeds (the recordings' and the recovery rounds' root)."""
    ss = np.random.SeedSequence(seed)
    s_loc, s_nav, s_test, s_rounds, s_test_p = (int(s.generate_state(1)[0]) for s in ss.spawn(5))
    s_start = int(np.random.SeedSequence([s_rounds, 2000]).spawn(2)[0].generate_state(1)[0])
    return {
        "loc": s_loc,
        "nav": s_nav,
        "test": s_test,
        "test_p": s_test_p,
        "rounds": s_rounds,
        "start": s_start,
    }


def train(
    world: World, cfg: ExperimentConfig, progress: bool = False, workers: int | None = None
) -> TrainResult:
    """Record the datasets and train localization, then navigation, then the recovery rounds.

    The recordings run on up to `workers` processes at once (default: one per available core);
    they do not depend on the number. With `nav_members` K > 1, K navigation draws are each
    trained with rounds of their own and joined (`RCHC.side_by_side`).
    """
    cfg = cfg.resolve(world)
    timings: dict[str, float] = {}
    seeds = _seeds(cfg.seed)
    t = time.perf_counter()
    plan = _recording_plan(cfg, seeds)
    members = cfg.nav_members
    # each navigation member is trained as a model of its own and they are joined at the end
    hier = dataclasses.replace(cfg.hierarchy, nav_members=1)
    # the reservoirs' weights are drawn on the worker that is done first with its recordings
    lines = job_lines(len(plan) + 1, workers)[: len(plan)]
    jobs = [
        partial(
            record,
            world,
            r.samples,
            r.robots,
            r.seed,
            perturb=r.perturb,
            progress=progress,
            desc=r.desc,
            supervisor=r.supervisor,
            bar_position=line,
        )
        for r, line in zip(plan, lines, strict=True)
    ]
    note(f"record {len(plan)} datasets, draw the reservoirs", progress)
    *recorded, model = run_jobs([*jobs, partial(RCHC.create, world, hier)], workers)
    own = members - 1 if cfg.member_nav_data else 0
    member_recordings = recorded[len(recorded) - own :] if own else []
    loc_set, nav_set, test_set, test_set_perturbed, *starts = recorded[: len(recorded) - own]
    nav_sets = [nav_set, *starts]
    timings["datasets"] = time.perf_counter() - t

    t = time.perf_counter()
    note("fit localization", progress)
    model.fit_localization([loc_set])
    timings["train_localization"] = time.perf_counter() - t
    member_nav_sets: list[list[Dataset]] | None = None
    if members == 1:
        t = time.perf_counter()
        note("fit navigation", progress)
        model.fit_navigation(nav_sets)
        timings["train_navigation"] = time.perf_counter() - t
        nav_sets = _recovery_rounds(world, model, cfg, seeds["rounds"], nav_sets, timings, progress)
    else:
        first = model.config.nav_draw
        member_base = [nav_sets] + (
            [[data, *starts] for data in member_recordings] if own else [nav_sets] * (members - 1)
        )
        t, t_rounds = time.perf_counter(), timings.get("recovery", 0.0)

        def then(member: RCHC, line: int | None) -> list[Dataset]:
            base = list(member_base[member.config.nav_draw - first])
            return _recovery_rounds(
                world, member, cfg, seeds["rounds"], base, timings, progress, line
            )

        note(f"train {members} navigation members", progress)
        draws = _train_draws(model, member_base, workers, then)
        model = RCHC.side_by_side([m for m, _ in draws])
        # this process's datasets, not a worker's copies of them
        member_nav_sets = [
            base + sets[len(base) :] for base, (_, sets) in zip(member_base, draws, strict=True)
        ]
        nav_sets = []
        for x in (x for sets in member_nav_sets for x in sets):
            if all(x is not y for y in nav_sets):
                nav_sets.append(x)
        # the other members' fits and rounds, beyond member 0's rounds
        t_rounds = timings.get("recovery", 0.0) - t_rounds
        timings["navigation_members"] = time.perf_counter() - t - t_rounds
    loc_sets = [loc_set]
    member_nav_sets = member_nav_sets if members > 1 else None
    model.info["datasets"] = {
        name: [
            {
                "samples": d.n_samples,
                "seed": d.meta["seed"],
                "driver": d.meta["driver"],
                "collisions": d.meta["collisions"],
            }
            for d in sets
        ]
        for name, sets in (("localization", loc_sets), ("navigation", nav_sets))
    }
    return TrainResult(
        model, loc_sets, nav_sets, test_set, timings, test_set_perturbed, cfg, member_nav_sets
    )


def _recovery_rounds(
    world: World,
    model: RCHC,
    cfg: ExperimentConfig,
    s_rounds: int,
    nav_sets: list[Dataset],
    timings: dict[str, float],
    progress: bool,
    bar_position: int | None = None,
) -> list[Dataset]:
    """`cfg.recovery_rounds` rounds on `model`, in place: the controller drives for a while
    (masked out of the targets), then the supervisor takes over and demonstrates the recovery
    from where the controller strayed; navigation is refitted after each. Returns the
    navigation datasets with the rounds' data."""
    t = time.perf_counter()
    for r in range(cfg.recovery_rounds):
        s_rec, s_hand = (
            int(x.generate_state(1)[0])
            for x in np.random.SeedSequence([s_rounds, 3000 + r]).spawn(2)
        )
        samples = cfg.recovery_samples if r == 0 else cfg.later_recovery_samples
        driver = ControllerDriver(
            model, cfg.recovery_robots, tuple(cfg.recovery_steps), s_hand, keep_features=True
        )
        data = record(
            world,
            samples,
            cfg.recovery_robots,
            s_rec,
            perturb=False,
            driver=driver,
            mask_driver=True,
            progress=progress,
            desc=f"data: recovery round {r + 1}",
            supervisor=cfg.supervisor,
            bar_position=bar_position,
        )
        # the refit takes the navigation states the controller computed on the drive
        note(f"recovery round {r + 1}: refit navigation", progress)
        features = {data: driver.ctrl.navigation_features()}
        del driver  # and the per-update states it kept (the refit reads the stacked copy)
        nav_sets.append(data)
        model.fit_navigation(nav_sets, features=features)
    timings["recovery"] = timings.get("recovery", 0.0) + time.perf_counter() - t
    return nav_sets


def member_nav_seed(s_nav: int, k: int) -> int:
    """Seed of navigation member k's own recording (k >= 1; member 0 has the seed's, `s_nav`)."""
    return int(np.random.SeedSequence([s_nav, 77, k]).generate_state(1)[0])


def _train_draws(
    model: RCHC,
    nav_sets: Sequence[Sequence[Dataset]],
    workers: int | None,
    then: Callable[[RCHC, int | None], Any],
) -> list[tuple[RCHC, Any]]:
    """`model` and its next len(nav_sets) - 1 draws of the navigation module, draw k fitted on
    `nav_sets[k]` and trained further by `then(draw, progress-bar line)`: [(draw, then's
    result)], in draw order.

    The odd ones are trained on a worker process (where there is one) while this one trains the
    even ones; each draw is the same wherever it is trained.
    """
    first, lines, n = model.config.nav_draw, job_lines(2, workers), len(nav_sets)

    def lane(ks: range, line: int | None) -> list[tuple[RCHC, Any]]:
        out = []
        for k in ks:
            draw = model.redraw_navigation(first + k) if k else model
            if draw.nav_readout is None:
                draw.fit_navigation(nav_sets[k])
            out.append((draw, then(draw, line)))
        return out

    odd = background_job(partial(lane, range(1, n, 2), lines[1]), workers) if n > 1 else None
    try:
        done = lane(range(0, n, 1 if odd is None else 2), lines[0])
    finally:
        # waits for the worker, also when a draw here failed
        done_odd = [] if odd is None else odd()
    return sorted(done + done_odd, key=lambda d: d[0].config.nav_draw)
