"""Training: the recordings, the two stages, the recovery rounds and the navigation members."""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass
from functools import partial
from typing import Any

import numpy as np

from rcnav.env.world import World
from rcnav.experiment.config import HANDOVER_WARMUP, ExperimentConfig
from rcnav.parallel import background_job, job_lines, run_jobs
from rcnav.progress import note
from rcnav.rchc.controller import Controller
from rcnav.rchc.fitting import NavigationFit
from rcnav.rchc.model import RCHC
from rcnav.seeds import SeedTree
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
    # the test drives never kidnap: offline localization is scored on plain drives
    test_sup = dataclasses.replace(loc_sup, kidnap_share=0.0)
    nav_robots = cfg.nav_robots or cfg.robots
    # few long test sequences, as in the paper's single 50,000-step test drive
    test_robots = int(np.clip(cfg.test_samples // 12_500, 1, cfg.robots))
    plan = [
        _Recording(
            cfg.loc_samples, cfg.robots, seeds["loc"], cfg.perturb, "data: localization", loc_sup
        ),
        _Recording(cfg.nav_samples, nav_robots, seeds["nav"], cfg.perturb, "data: navigation", sup),
        _Recording(cfg.test_samples, test_robots, seeds["test"], False, "data: test", test_sup),
        _Recording(
            cfg.test_samples, test_robots, seeds["test_p"], True, "data: test, perturbed", test_sup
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
            member_nav_seed(seeds["root"], k),
            cfg.perturb,
            f"data: navigation, member {k}",
            sup,
        )
        for k in range(1, own + 1)
    ]
    return plan


#: the training's recordings: their keys in `_seeds` and their names in the seed tree
_RECORDING_SEEDS = {
    "loc": "localization",
    "nav": "navigation",
    "test": "test",
    "test_p": "test perturbed",
    "start": "fresh starts",
}


def training_seeds(seed: int) -> SeedTree:
    """The node of the seed tree all of a training's draws come from."""
    return SeedTree(seed).child("train")


def _seeds(seed: int) -> dict[str, int]:
    """The recordings' seeds (children of `training_seeds`) and the experiment seed."""
    tree = training_seeds(seed)
    out = {key: tree.child("data", name).integer() for key, name in _RECORDING_SEEDS.items()}
    return {**out, "root": seed}


class StageTimer:
    """Wall time of the training's named stages, summed over repeats, each announced on the
    progress output as it begins."""

    def __init__(self, progress: bool = False) -> None:
        self.timings: dict[str, float] = {}
        self.progress = progress

    @contextmanager
    def stage(self, name: str, text: str | None = None) -> Iterator[None]:
        """Time the block as stage `name` (announced as `text`, if given)."""
        if text:
            note(text, self.progress)
        t = time.perf_counter()
        try:
            yield
        finally:
            self.add(name, time.perf_counter() - t)

    def add(self, name: str, seconds: float) -> None:
        self.timings[name] = self.timings.get(name, 0.0) + seconds


@dataclass
class _Recorded:
    """The supervisor's recordings of a training and the untrained model."""

    loc: Dataset
    test: Dataset
    test_perturbed: Dataset
    member_nav: list[list[Dataset]]
    """Each navigation member's base data: its navigation recording and the fresh starts."""
    model: RCHC


def record_datasets(
    world: World, cfg: ExperimentConfig, seeds: dict[str, int], progress: bool, workers: int | None
) -> _Recorded:
    """Stage 'record': every supervisor recording of `_recording_plan`, and the reservoirs'
    random weights drawn on whichever worker is done first."""
    plan = _recording_plan(cfg, seeds)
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
    # each navigation member is trained as a model of its own and they are joined at the end
    hier = dataclasses.replace(cfg.hierarchy, nav_members=1)
    *recorded, model = run_jobs([*jobs, partial(RCHC.create, world, hier)], workers)
    members = cfg.nav_members
    own = members - 1 if cfg.member_nav_data else 0
    member_recordings = recorded[len(recorded) - own :] if own else []
    loc_set, nav_set, test_set, test_set_perturbed, *starts = recorded[: len(recorded) - own]
    base = [nav_set, *starts]
    member_nav = [base] + (
        [[data, *starts] for data in member_recordings] if own else [base] * (members - 1)
    )
    return _Recorded(loc_set, test_set, test_set_perturbed, member_nav, model)


def fit_member(member: RCHC, nav_sets: Sequence[Dataset]) -> NavigationFit:
    """Stage 'fit a navigation member': its readout on its base data; the sums, for its rounds."""
    fit = NavigationFit(member)
    fit.add(nav_sets)
    fit.solve()
    return fit


def recovery_round(
    world: World,
    fit: NavigationFit,
    cfg: ExperimentConfig,
    r: int,
    seeds: SeedTree,
    progress: bool,
    bar_position: int | None = None,
) -> Dataset:
    """Stage 'recovery round' r on `fit`'s model, in place: the controller drives for a while
    (masked out of the targets), then the supervisor takes over and demonstrates the recovery
    from where the controller strayed; the navigation readout is refitted with the round's data
    (the navigation states the controller computed on the drive). Returns the round's data.
    Its draws come from `seeds` (the member's node of the seed tree), child ("recovery", r)."""
    node = seeds.child("recovery", r)
    s_rec, s_hand = node.child("data").integer(), node.child("handover").integer()
    samples = cfg.recovery_samples if r == 0 else cfg.later_recovery_samples
    driver = ControllerDriver(
        fit.model, cfg.recovery_robots, tuple(cfg.recovery_steps), s_hand, keep_features=True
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
    note(f"recovery round {r + 1}: refit navigation", progress)
    features = {data: driver.ctrl.navigation_features()}
    del driver  # and the per-update states it kept (the refit reads the stacked copy)
    fit.add([data], features)
    fit.solve()
    return data


def train_member(
    world: World,
    member: RCHC,
    nav_sets: Sequence[Dataset],
    cfg: ExperimentConfig,
    seeds: SeedTree,
    timer: StageTimer,
    bar_position: int | None = None,
) -> list[Dataset]:
    """One navigation member: its fit, then its recovery rounds (draws from `seeds`, the
    member's node of the seed tree). Returns its datasets."""
    with timer.stage("train_navigation"):
        fit = fit_member(member, nav_sets)
    with timer.stage("recovery"):
        for r in range(cfg.recovery_rounds):
            recovery_round(world, fit, cfg, r, seeds, timer.progress, bar_position)
    return fit.datasets


def train(
    world: World, cfg: ExperimentConfig, progress: bool = False, workers: int | None = None
) -> TrainResult:
    """Record the datasets, fit localization, fit each navigation member and its recovery
    rounds, and join the members (the ensemble, `RCHC.side_by_side`).

    The recordings run on up to `workers` processes at once (default: one per available core);
    they do not depend on the number, and neither does the ensemble, whose odd members train on
    a worker while this process trains the even ones.
    """
    cfg = cfg.resolve(world)
    timer = StageTimer(progress)
    seeds = _seeds(cfg.seed)
    text = f"record {len(_recording_plan(cfg, seeds))} datasets, draw the reservoirs"
    with timer.stage("datasets", text):
        rec = record_datasets(world, cfg, seeds, progress, workers)
    model = rec.model
    with timer.stage("train_localization", "fit localization"):
        model.fit_localization([rec.loc])
    if cfg.nav_members == 1:
        note("fit navigation", progress)
        # a member's node is named by its reservoir draw: member k of an ensemble is the model
        # trained alone with that draw
        tree = training_seeds(cfg.seed).child("member", model.config.nav_draw)
        member_sets = [train_member(world, model, rec.member_nav[0], cfg, tree, timer)]
    else:
        note(f"train {cfg.nav_members} navigation members", progress)
        t, rounds_before = time.perf_counter(), timer.timings.get("recovery", 0.0)

        def then(member: RCHC, line: int | None) -> list[Dataset]:
            k = member.config.nav_draw - model.config.nav_draw
            tree = training_seeds(cfg.seed).child("member", member.config.nav_draw)
            return train_member(world, member, rec.member_nav[k], cfg, tree, timer, line)

        draws = _train_draws(model, cfg.nav_members, workers, then)
        model = RCHC.side_by_side([m for m, _ in draws])
        # this process's datasets, not a worker's copies of them
        member_sets = [
            base + sets[len(base) :] for base, (_, sets) in zip(rec.member_nav, draws, strict=True)
        ]
        # the members' fits and the other members' rounds, beyond this process's rounds
        rounds_here = timer.timings.get("recovery", 0.0) - rounds_before
        timer.timings.pop("train_navigation", None)
        timer.add("navigation_members", time.perf_counter() - t - rounds_here)
    nav_sets: list[Dataset] = []
    for x in (x for sets in member_sets for x in sets):
        if all(x is not y for y in nav_sets):
            nav_sets.append(x)
    loc_sets = [rec.loc]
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
        model,
        loc_sets,
        nav_sets,
        rec.test,
        timer.timings,
        rec.test_perturbed,
        cfg,
        member_sets if cfg.nav_members > 1 else None,
    )


def member_nav_seed(seed: int, k: int) -> int:
    """Seed of navigation member k's own recording (k >= 1; member 0 has the navigation data's)."""
    return training_seeds(seed).child("member", k, "data", "navigation").integer()


def _train_draws(
    model: RCHC,
    n: int,
    workers: int | None,
    then: Callable[[RCHC, int | None], Any],
) -> list[tuple[RCHC, Any]]:
    """`model` and its next n - 1 draws of the navigation module, each trained by
    `then(draw, progress-bar line)`: [(draw, then's result)], in draw order.

    The odd ones are trained on a worker process (where there is one) while this one trains the
    even ones; each draw is the same wherever it is trained.
    """
    first, lines = model.config.nav_draw, job_lines(2, workers)

    def lane(ks: range, line: int | None) -> list[tuple[RCHC, Any]]:
        out = []
        for k in ks:
            draw = model.redraw_navigation(first + k) if k else model
            out.append((draw, then(draw, line)))
        return out

    odd = background_job(partial(lane, range(1, n, 2), lines[1]), workers) if n > 1 else None
    try:
        done = lane(range(0, n, 1 if odd is None else 2), lines[0])
    finally:
        # waits for the worker, also when a draw here failed
        done_odd = [] if odd is None else odd()
    return sorted(done + done_odd, key=lambda d: d[0].config.nav_draw)
