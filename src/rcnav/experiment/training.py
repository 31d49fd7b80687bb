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
    rounds: list[dict[str, Any]]
    test_set_perturbed: Dataset | None = None
    # each navigation member's datasets (the base data and its own rounds); None: [nav_sets]
    member_nav_sets: list[list[Dataset]] | None = None

    @property
    def oracle_sets(self) -> list[list[Dataset]]:
        """What each navigation member was fitted on: the oracle ablation's refit (`evaluate`)."""
        return self.member_nav_sets or [self.nav_sets]


def train(
    world: World,
    cfg: ExperimentConfig,
    progress: bool = False,
    evaluate_round: Callable[[RCHC], dict[str, Any]] | None = None,
    workers: int | None = None,
) -> TrainResult:
    """Record the datasets and train localization then navigation.

    The datasets are recorded on up to `workers` processes at once (default: one per available
    core); they do not depend on the number.

    The navigation data are one long recording plus `start_samples` of short drives from fresh
    starts (each robot at a random pose in a goal room, no perturbation bursts). Optional
    extras: rounds of localization on the controller's own drives, `recovery_rounds_for(world)`
    rounds of the supervisor's recoveries from the controller's drives, and DAgger rounds. With
    `nav_members_for(world)` K > 1, K draws are each trained with rounds of their own and joined
    (`RCHC.side_by_side`); with `member_nav_data` each draw after the first has a navigation
    recording of its own (the fresh starts shared).
    """
    timings: dict[str, float] = {}
    ss = np.random.SeedSequence(cfg.seed)
    s_loc, s_nav, s_test, s_dag, s_test_p = (int(s.generate_state(1)[0]) for s in ss.spawn(5))

    t = time.perf_counter()
    sup = cfg.supervisor
    # the localization data and the test drive may come from a supervisor of their own
    loc_sup = cfg.loc_supervisor or sup
    # Few long test sequences, as in the paper's single 50,000-step test drive: the supervisor's
    # own drives (the paper's had no perturbation bursts), and a second drive with bursts.
    test_robots = int(np.clip(cfg.test_samples // 12_500, 1, cfg.robots))

    # (samples, robots, seed, bursts, description, supervisor) of each recording
    def nav_recording(seed: int, desc: str) -> tuple:
        return (
            cfg.nav_samples_for(world),
            cfg.nav_robots or cfg.robots,
            seed,
            cfg.perturb,
            desc,
            sup,
        )

    plan = [
        (cfg.loc_samples, cfg.robots, s_loc, cfg.perturb, "data: localization", loc_sup),
        nav_recording(s_nav, "data: navigation"),
        (cfg.test_samples, test_robots, s_test, False, "data: test", loc_sup),
        (cfg.test_samples, test_robots, s_test_p, True, "data: test, perturbed", loc_sup),
    ]
    if cfg.start_samples:
        # `robots` short sequences (by default 32 of about 940 steps): many segments that begin
        # at a random pose in a goal room, facing any way
        s_start = int(np.random.SeedSequence([s_dag, 2000]).spawn(2)[0].generate_state(1)[0])
        plan.append((cfg.start_samples, cfg.robots, s_start, False, "data: fresh starts", sup))
    # the reservoirs' weights (their spectral radii take a while) are drawn on the worker that
    # is done first with its recordings
    hier = dataclasses.replace(cfg.hierarchy_for(world), seed=cfg.seed)
    # with navigation members, each is trained as a model of its own and they are joined after
    # their rounds
    members = hier.nav_members
    hier = dataclasses.replace(hier, nav_members=1)
    own = members - 1 if cfg.member_nav_data else 0
    plan += [
        nav_recording(member_nav_seed(s_nav, k), f"data: navigation, member {k}")
        for k in range(1, own + 1)
    ]
    note(f"record {len(plan)} datasets, draw the reservoirs", progress)
    *recorded, model = run_jobs(
        [
            partial(
                record,
                world,
                n,
                n_robots,
                seed,
                perturb=perturb,
                progress=progress,
                desc=desc,
                supervisor=supervisor,
                bar_position=line,
            )
            for (n, n_robots, seed, perturb, desc, supervisor), line in zip(
                plan, job_lines(len(plan) + 1, workers)[: len(plan)], strict=True
            )
        ]
        + [partial(RCHC.create, world, hier)],
        workers,
    )
    member_recordings = recorded[len(recorded) - own :] if own else []
    loc_set, nav_set, test_set, test_set_perturbed, *starts = recorded[: len(recorded) - own]
    nav_sets = [nav_set, *starts]
    timings["datasets"] = time.perf_counter() - t

    t = time.perf_counter()
    note("fit localization", progress)
    model.fit_localization([loc_set])
    timings["train_localization"] = time.perf_counter() - t
    if members == 1:
        # (navigation members are each fitted in their lane below)
        t = time.perf_counter()
        note("fit navigation", progress)
        model.fit_navigation(nav_sets)
        timings["train_navigation"] = time.perf_counter() - t

    # The oracle ablation's sums over the navigation data so far (they need no localization),
    # on a worker while this process records the rounds below; its refit then adds the rest.
    # (Navigation members sum their own data in their lanes, after their rounds.)
    base_nav_sets = list(nav_sets)
    member_nav_sets = None
    oracle_sums = None
    refit = cfg.oracle and cfg.oracle_refit
    if refit and cfg.recovery_rounds_for(world) + cfg.dagger_rounds > 0 and members == 1:
        oracle_sums = background_job(
            partial(model.navigation_sums, base_nav_sets, oracle=True), workers
        )
    try:
        if members == 1:
            loc_sets, nav_sets, rounds = _train_rounds(
                world, model, cfg, s_dag, [loc_set], nav_sets, timings, evaluate_round, progress
            )
        else:
            # member k is the model `train` gives with nav_draw = k on its navigation data, bit
            # for bit
            first = model.config.nav_draw
            member_base = [base_nav_sets] + (
                [[data, *starts] for data in member_recordings]
                if own
                else [base_nav_sets] * (members - 1)
            )
            stages = ("self_localization", "recovery", "dagger", "oracle_sums")
            t, t_rounds = time.perf_counter(), sum(timings.get(x, 0.0) for x in stages)

            def then(member: RCHC, line: int | None) -> tuple:
                done = _train_rounds(
                    world,
                    member,
                    cfg,
                    s_dag,
                    [loc_set],
                    list(member_base[member.config.nav_draw - first]),
                    timings,
                    evaluate_round,
                    progress,
                    line,
                )
                sums = None
                if refit:
                    # each member's oracle sums over its own data, in its own lane
                    t_sums = time.perf_counter()
                    sums = member.navigation_sums(done[1], oracle=True)[0]
                    _add_time(timings, "oracle_sums", t_sums)
                return (*done, sums)

            note(f"train {members} navigation members", progress)
            draws = _train_draws(model, member_base, workers, then)
            model = RCHC.side_by_side([m for m, _ in draws])
            # one localization dataset list (the rounds leave it alone); every member's
            # navigation data
            loc_sets, _, rounds, _ = draws[0][1]
            # (this process's datasets, not a worker's copies of them)
            member_nav_sets = [
                base + x[1][len(base) :] for base, (_, x) in zip(member_base, draws, strict=True)
            ]
            nav_sets = []
            for x in (x for sets in member_nav_sets for x in sets):
                if all(x is not y for y in nav_sets):
                    nav_sets.append(x)
            if refit:
                model.keep_member_sums(member_nav_sets, True, [x[3] for _, x in draws])
            # the other members' fits and rounds, beyond member 0's rounds
            t_rounds = sum(timings.get(x, 0.0) for x in stages) - t_rounds
            timings["navigation_members"] = time.perf_counter() - t - t_rounds
    finally:
        # waits for the worker, also when a round failed
        t = time.perf_counter()
        note("wait for the oracle ablation's sums", progress and oracle_sums is not None)
        oracle_acc = None if oracle_sums is None else oracle_sums()
        timings["oracle_sums_wait"] = time.perf_counter() - t
    if oracle_acc is not None:
        model.keep_navigation_sums(base_nav_sets, True, oracle_acc)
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
        model, loc_sets, nav_sets, test_set, timings, rounds, test_set_perturbed, member_nav_sets
    )


def _train_rounds(
    world: World,
    model: RCHC,
    cfg: ExperimentConfig,
    s_dag: int,
    loc_sets: list[Dataset],
    nav_sets: list[Dataset],
    timings: dict[str, float],
    evaluate_round: Callable[[RCHC], dict[str, Any]] | None,
    progress: bool,
    bar_position: int | None = None,
) -> tuple[list[Dataset], list[Dataset], list[dict[str, Any]]]:
    """`train`'s rounds on `model`, in place: own-drive localization, recovery, DAgger.

    Returns the localization and navigation datasets with the rounds' data and the DAgger
    rounds' evaluations; the stage times add to `timings`. `bar_position`: the recordings'
    progress-bar line.
    """
    rounds: list[dict[str, Any]] = []
    t = time.perf_counter()
    for r in range(cfg.self_loc_rounds):
        # The controller's own drives, labelled by geometry, teach localization the paths it
        # will see in closed loop; navigation is refitted on the new predictions.
        _controller_round(
            world,
            model,
            cfg,
            cfg.dagger_samples,
            s_dag + 1000 + r,
            f"data: own drives {r + 1}",
            loc_sets,
            nav_sets,
            to_loc=True,
            to_nav=False,
            progress=progress,
            bar_position=bar_position,
        )
    _add_time(timings, "self_localization", t)
    t = time.perf_counter()
    for r in range(cfg.recovery_rounds_for(world)):
        # The controller drives for a while (masked out of the targets), then the supervisor
        # takes over: it demonstrates recoveries from where the controller itself strays.
        s_rec, s_hand = (
            int(x.generate_state(1)[0]) for x in np.random.SeedSequence([s_dag, 3000 + r]).spawn(2)
        )
        _controller_round(
            world,
            model,
            cfg,
            cfg.recovery_samples_for(world, r),
            s_rec,
            f"data: recovery round {r + 1}",
            loc_sets,
            nav_sets,
            to_loc=cfg.recovery_localization,
            to_nav=True,
            progress=progress,
            bar_position=bar_position,
            handover=tuple(cfg.recovery_steps),
            handover_seed=s_hand,
            n_robots=cfg.recovery_robots,
        )
    _add_time(timings, "recovery", t)
    t = time.perf_counter()
    for r in range(cfg.dagger_rounds):
        if evaluate_round is not None:
            rounds.append({"round": r, **evaluate_round(model)})
        _controller_round(
            world,
            model,
            cfg,
            cfg.dagger_samples,
            s_dag + r,
            f"data: DAgger round {r + 1}",
            loc_sets,
            nav_sets,
            to_loc=cfg.dagger_localization,
            to_nav=True,
            progress=progress,
            bar_position=bar_position,
        )
    if cfg.dagger_rounds and evaluate_round is not None:
        rounds.append({"round": cfg.dagger_rounds, **evaluate_round(model)})
    _add_time(timings, "dagger", t)
    return loc_sets, nav_sets, rounds


def _add_time(timings: dict[str, float], stage: str, t: float) -> None:
    """Add the seconds since perf_counter() value t to timings[stage]."""
    timings[stage] = timings.get(stage, 0.0) + time.perf_counter() - t


def _controller_round(
    world: World,
    model: RCHC,
    cfg: ExperimentConfig,
    n_samples: int,
    seed: int,
    desc: str,
    loc_sets: list[Dataset],
    nav_sets: list[Dataset],
    *,
    to_loc: bool,
    to_nav: bool,
    progress: bool,
    handover: tuple[int, int, int, int] | None = None,
    handover_seed: int = 0,
    n_robots: int | None = None,
    bar_position: int | None = None,
) -> None:
    """Record a drive led by `model`'s controller, add it to the chosen data and refit.

    With `handover` the controller and the supervisor take turns and the controller's steps are
    masked out of the targets (recovery rounds); without it the controller drives throughout.
    Localization is refitted if the drive joined its data; navigation is refitted always, on
    the states the controller computed on the drive where localization stays as it drove.
    """
    n_robots = n_robots or cfg.robots
    # the navigation states the controller computes on the drive are those of the refit, unless
    # localization is refitted first
    keep = to_nav and not to_loc
    driver = ControllerDriver(model, n_robots, handover, handover_seed, keep)
    data = record(
        world,
        n_samples,
        n_robots,
        seed,
        perturb=False,
        driver=driver,
        mask_driver=handover is not None,
        progress=progress,
        desc=desc,
        supervisor=cfg.supervisor,
        bar_position=bar_position,
    )
    stage = desc.removeprefix("data: ")
    note(f"{stage}: refit {'localization and ' if to_loc else ''}navigation", progress)
    features = {data: driver.ctrl.navigation_features()} if keep else None
    del driver  # and the per-update states it kept (the refit reads the stacked copy)
    if to_nav:
        nav_sets.append(data)
    if to_loc:
        loc_sets.append(data)
        model.fit_localization(loc_sets)
    model.fit_navigation(nav_sets, features=features)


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
