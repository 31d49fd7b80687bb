"""The paper's experiment end to end: datasets -> two-stage training -> evaluation -> report."""

from __future__ import annotations

import dataclasses
import os
import tempfile
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from functools import partial
from pathlib import Path
from typing import Any

import numpy as np

from rcnav.datasets import PAPER_SIZES, Dataset, record
from rcnav.errors import ConfigError
from rcnav.evaluation import (
    WARMUP_DRIVERS,
    ClosedLoopResult,
    closed_loop,
    localization_accuracy,
    wrong_doorways,
)
from rcnav.fileio import atomic_write_bytes, atomic_write_json
from rcnav.hierarchy import RCHC, Controller, HierarchyConfig
from rcnav.report import FIGURES, REPORT_FILES, markdown_report, paper_results, write_figures
from rcnav.supervisor import SupervisorConfig
from rcnav.threads import background_job, job_lines, run_jobs, thread_map
from rcnav.world import World

#: steps the supervisor drives first in a recovery round (U[lo, hi]), for the slow reservoir
HANDOVER_WARMUP = (1000, 2000)
#: recovery-round samples per route between goal rooms, unless `recovery_samples` is set
RECOVERY_SAMPLES_PER_ROUTE = 30_000
#: worlds with more routes between goal rooms get two navigation members and two recovery
#: rounds unless `nav_members` / `recovery_rounds` is set (E2's 12 routes: 2; E1's 6: 1)
ONE_MEMBER_ROUTES = 6


def _many_routes(world: World) -> bool:
    """Whether `world` has more than `ONE_MEMBER_ROUTES` routes between goal rooms."""
    return len(world.routes) > ONE_MEMBER_ROUTES


@dataclass(frozen=True)
class ExperimentConfig:
    """Sizes and protocol of one reproduction (the paper's unless noted; `quick()`: smoke runs)."""

    # twice the paper's 500,000, for the 1000-unit localization reservoir (see HierarchyConfig)
    loc_samples: int = 2 * PAPER_SIZES["loc_train"]
    # None: sized by the world's routes (`nav_samples_for`): E1 the paper's 100,000, E2 380,000
    nav_samples: int | None = None
    test_samples: int = PAPER_SIZES["loc_test"]
    robots: int = 32
    nav_robots: int = 0
    # the navigation ridge of `hierarchy` is per 100,000 navigation samples
    scale_nav_ridge: bool = True
    dagger_rounds: int = 0
    dagger_samples: int = 100_000
    dagger_localization: bool = True
    self_loc_rounds: int = 0
    # short supervisor drives from fresh starts, added to the navigation data: E2 98 / 413
    # shortest paths against 88 / 409 (69 runs a seed, seeds 0-5), E1 330 / 378 against 323
    start_samples: int = 30_000
    # the supervisor's recoveries from where the controller strays, added to the navigation data:
    # E2 442 / 828 shortest paths against 398, E1 744 / 756 against 730 (seeds 0-11)
    # None: `recovery_rounds_for(world)`, two in worlds of more than `ONE_MEMBER_ROUTES` routes
    # between goal rooms (E2), one in the others (E1)
    recovery_rounds: int | None = None
    # the first round's samples; None: sized by the world's routes (`recovery_samples_for`): E1
    # 180,000, E2 360,000
    recovery_samples: int | None = None
    # each later round's samples; None: the first round's (E2 360,000: seeds 0-23, 69 runs a
    # drive, held-out 3295 / 3312 completed against 3288 with 180,000, 25 failed runs of 4968
    # over three drives against 38, 1.05-1.07 times the time)
    later_recovery_samples: int | None = None
    recovery_robots: int = 16
    recovery_steps: tuple[int, int, int, int] = (50, 300, 100, 400)
    recovery_localization: bool = False
    # navigation draws averaged (`HierarchyConfig.nav_members`); None: `nav_members_for(world)`,
    # two in E2 (seeds 0-23, 69 runs each, on the same recording: 1610 / 1656 shortest paths,
    # 1621 completions against 1575, 1594 with one), one in E1 (63 / 63 on every seed already)
    nav_members: int | None = None
    # each navigation member after the first trained on a navigation recording of its own (the
    # fresh starts shared): E2 seeds 0-23 1645 / 1656 shortest paths, 1647 completions against
    # 1610, 1621 with all on the first one (False)
    member_nav_data: bool = True
    # units of the memory reservoir (`hierarchy.memory.n_units`), a sparse W keeping its
    # connections a unit (connectivity scaled by n_units / memory_units); None: the hierarchy's
    # 800. E2 seeds 0-23, three drives of 69 runs: 1600 4965 / 4968 completed against 4956, at
    # 1.6 times the reproduction's time; 1200 worse (see docs/experiments.md)
    memory_units: int | None = None
    nav_runs: int = 0
    kidnap_runs: int = 12
    oracle: bool = True
    # the oracle ablation's navigation readout refitted on the true rooms before its drive (the
    # module a perfect localization would train); False: the trained readout, fed the true rooms
    # (E2 seeds 0-23: 1640 / 1656 shortest paths, 1648 completions; refitted 1640, 1649, at
    # about a quarter more time)
    oracle_refit: bool = False
    # who drives the closed-loop warm-up segments (`evaluation.closed_loop`): E2 672 / 828
    # shortest paths over seeds 0-11 with the supervisor, 510 / 828 with the controller (both
    # with Table I's 400-unit localization)
    warmup: str = "supervisor"
    hierarchy: HierarchyConfig = field(default_factory=HierarchyConfig)
    # navigation data and fresh starts; localization data and test drives (None: `supervisor`)
    supervisor: SupervisorConfig = field(default_factory=SupervisorConfig)
    loc_supervisor: SupervisorConfig | None = None
    perturb: bool = True
    seed: int = 0

    def __post_init__(self) -> None:
        for name in ("nav_samples", "recovery_samples", "later_recovery_samples", "memory_units"):
            v = getattr(self, name)
            if v is not None and not (isinstance(v, int) and not isinstance(v, bool) and v >= 1):
                raise ConfigError(
                    f"ExperimentConfig.{name}: must be a positive integer or None, got {v!r}"
                )
        if self.memory_units is not None and self.hierarchy.memory is None:
            raise ConfigError(
                f"ExperimentConfig.memory_units: {self.memory_units} set, but hierarchy.memory is "
                "None (no memory reservoir to size)"
            )
        positive = (
            "loc_samples",
            "test_samples",
            "robots",
            "dagger_samples",
            "recovery_robots",
        )
        for name in positive:
            v = getattr(self, name)
            if not (isinstance(v, int) and not isinstance(v, bool) and v >= 1):
                raise ConfigError(f"ExperimentConfig.{name}: must be a positive integer, got {v!r}")
        if self.warmup not in WARMUP_DRIVERS:
            raise ConfigError(
                f"ExperimentConfig.warmup: must be one of {WARMUP_DRIVERS}, got {self.warmup!r}"
            )
        rs = tuple(self.recovery_steps)
        if not (
            len(rs) == 4
            and all(isinstance(x, int) for x in rs)
            and 1 <= rs[0] <= rs[1]
            and 1 <= rs[2] <= rs[3]
        ):
            raise ConfigError(
                "ExperimentConfig.recovery_steps: need 1 <= controller min <= max and "
                f"1 <= supervisor min <= max, got {self.recovery_steps!r}"
            )
        counts = (
            "nav_robots",
            "dagger_rounds",
            "nav_runs",
            "kidnap_runs",
            "self_loc_rounds",
            "start_samples",
            "seed",
        )
        for name in counts:
            v = getattr(self, name)
            if not (isinstance(v, int | np.integer) and not isinstance(v, bool) and v >= 0):
                raise ConfigError(f"ExperimentConfig.{name}: must be an integer >= 0, got {v!r}")
        v = self.recovery_rounds
        if v is not None and not (isinstance(v, int) and not isinstance(v, bool) and v >= 0):
            raise ConfigError(
                f"ExperimentConfig.recovery_rounds: must be an integer >= 0 or None, got {v!r}"
            )
        if self.recovery_samples is not None:
            self._check_recovery_steps(self.recovery_samples)
        if self.later_recovery_samples is not None and (v is None or v > 1):
            self._check_recovery_steps(self.later_recovery_samples, "later_recovery_samples")
        m = self.nav_members
        if m is not None and not (isinstance(m, int) and not isinstance(m, bool) and m >= 1):
            raise ConfigError(
                f"ExperimentConfig.nav_members: must be a positive integer or None, got {m!r}"
            )
        if self.hierarchy.nav_members != 1:
            raise ConfigError(
                "ExperimentConfig.hierarchy.nav_members: leave it 1 and set "
                "ExperimentConfig.nav_members (the experiment's navigation members)"
            )
        clash = self._one_member_options()
        if (m or 1) > 1 and clash:
            raise ConfigError(
                f"ExperimentConfig.{clash[0]}: not available with nav_members > 1 (the members "
                "share one localization module and are trained apart); set nav_members=1"
            )

    def _one_member_options(self) -> list[str]:
        """The options set that need a single navigation member."""
        return [
            name
            for name, on in (
                ("dagger_rounds", self.dagger_rounds > 0),
                ("self_loc_rounds", self.self_loc_rounds > 0),
                ("recovery_localization", self.recovery_localization),
            )
            if on
        ]

    def _check_recovery_steps(self, samples: int, name: str = "recovery_samples") -> None:
        """Each recovery robot must drive past the supervisor's warm-up."""
        steps = -(-samples // self.recovery_robots)
        if self.recovery_rounds != 0 and steps <= HANDOVER_WARMUP[1]:
            raise ConfigError(
                f"ExperimentConfig.{name} / recovery_robots: {samples} samples give "
                f"each recovery robot {steps} steps, not more than the supervisor's warm-up of "
                f"up to {HANDOVER_WARMUP[1]}, so the controller would never drive"
            )

    @classmethod
    def quick(cls, **kw: Any) -> ExperimentConfig:
        """A smoke-sized run (seconds): small datasets, few runs."""
        base = dict(
            loc_samples=40_000,
            nav_samples=20_000,
            test_samples=8_000,
            robots=16,
            dagger_rounds=0,
            dagger_samples=10_000,
            start_samples=8_000,
            recovery_samples=8_000,
            later_recovery_samples=6_000,
            recovery_robots=2,
            nav_runs=8,
            kidnap_runs=2,
            oracle=False,
        )
        base.update(kw)
        return cls(**base)

    def runs_for(self, world: World) -> int:
        """Scored navigation runs: the paper's 63 (E1) / 23 (E2), else 10 per route."""
        if self.nav_runs:
            return self.nav_runs
        return paper_results(world.name, world.sha256).get("runs", 10 * len(world.routes))

    def nav_samples_for(self, world: World) -> int:
        """Navigation samples: as set, else 100 per cm of the routes between goal rooms.

        The paper's E1 data hold 100,000 samples for its six routes, 1,000 cm along the doorways;
        the same density, to the nearest 20,000 and at least 100,000, gives E2 (3,731 cm over 12
        routes, some of four rooms) 380,000. With the paper's 100,000 the E2 data never hold a
        complete four-room route. E2 over seeds 0-11: see the README.
        """
        if self.nav_samples is not None:
            return self.nav_samples
        length = sum(world.path_length(world.route(a, b)) for a, b in world.routes)
        return max(PAPER_SIZES["nav_train"], int(round(100 * length / 20_000)) * 20_000)

    def recovery_rounds_for(self, world: World) -> int:
        """Recovery rounds: as set, else 2 in worlds of more than `ONE_MEMBER_ROUTES` routes
        between goal rooms and 1 in the others."""
        if self.recovery_rounds is not None:
            return self.recovery_rounds
        return 2 if _many_routes(world) else 1

    def recovery_samples_for(self, world: World, r: int = 0) -> int:
        """Samples of recovery round r (0: the first): as set, else 30,000 per route between goal
        rooms; a later round without `later_recovery_samples` takes the first round's size.

        E1's six routes give 180,000 (every one of seeds 0-11 takes 63 / 63 shortest paths),
        E2's twelve 360,000 in each of its two rounds (seeds 0-23: 1575 / 1656 shortest paths
        against 1512 with 180,000 in one round; 25 failed runs of 4968 against 38 with a second
        round of 180,000).
        """
        if r > 0 and self.later_recovery_samples is not None:
            return self.later_recovery_samples
        if self.recovery_samples is not None:
            return self.recovery_samples
        n = RECOVERY_SAMPLES_PER_ROUTE * len(world.routes)
        self._check_recovery_steps(n, "recovery_samples")
        return n

    def nav_members_for(self, world: World) -> int:
        """Navigation members: as set, else 2 in worlds of more than `ONE_MEMBER_ROUTES` routes
        between goal rooms and 1 in the others or with an option that needs one member."""
        if self.nav_members is not None:
            return self.nav_members
        if not _many_routes(world) or self._one_member_options():
            return 1
        return 2

    def hierarchy_for(self, world: World) -> HierarchyConfig:
        """`hierarchy` with `nav_members_for(world)`, `memory_units` (if set) and the navigation
        ridge scaled to the navigation samples (if enabled)."""
        h = dataclasses.replace(self.hierarchy, nav_members=self.nav_members_for(world))
        mem, units = h.memory, self.memory_units
        if mem is not None and units is not None and units != mem.n_units:
            c = mem.connectivity
            if c < 1:
                c = min(1.0, c * (mem.n_units / units))
            h = dataclasses.replace(
                h, memory=dataclasses.replace(mem, n_units=units, connectivity=c)
            )
        if not self.scale_nav_ridge:
            return h
        ridge = h.nav.ridge * self.nav_samples_for(world) / PAPER_SIZES["nav_train"]
        return dataclasses.replace(h, nav=dataclasses.replace(h.nav, ridge=ridge))

    def to_dict(self) -> dict[str, Any]:
        """JSON-able dict."""
        return dataclasses.asdict(self)


class _ControllerDriver:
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
    model.fit_localization([loc_set])
    timings["train_localization"] = time.perf_counter() - t
    if members == 1:
        # (navigation members are each fitted in their lane below)
        t = time.perf_counter()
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
    driver = _ControllerDriver(model, n_robots, handover, handover_seed, keep)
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


def _drive_protocol(cfg: ExperimentConfig) -> dict[str, Any]:
    """The `closed_loop` arguments that `cfg` sets for every drive: who warms up, and how."""
    return {"warmup": cfg.warmup, "supervisor": cfg.supervisor}


def _timed(fn: Callable[..., Any], **kw: Any) -> tuple[Any, float]:
    """(fn(**kw), seconds it took)."""
    t = time.perf_counter()
    return fn(**kw), time.perf_counter() - t


def _oracle_drive(
    model: RCHC,
    oracle_sets: Sequence[Sequence[Dataset]] | None,
    n_runs: int,
    seed: int,
    **kw: Any,
) -> ClosedLoopResult:
    """The oracle ablation's drive: the true rooms as input, the readout refitted on them first."""
    if oracle_sets:
        model = model.copy()
        model.fit_navigation_members(oracle_sets, oracle=True)
    return closed_loop(model, n_runs, seed=seed, oracle=True, desc="eval: oracle rooms", **kw)


def _drive_summary(res: ClosedLoopResult, world: World) -> dict[str, Any]:
    """A drive's counts for the report, with the doorways by which its runs went wrong."""
    return {**res.summary(), "wrong_doorways": wrong_doorways(world, res.runs)}


def evaluate(
    model: RCHC,
    cfg: ExperimentConfig,
    test_set: Dataset | None = None,
    progress: bool = False,
    seed: int = 0,
    oracle_sets: Sequence[Sequence[Dataset]] | None = None,
    perturbed_test_set: Dataset | None = None,
    workers: int | None = None,
) -> tuple[dict[str, Any], dict[str, Any]]:
    """Localization accuracy, closed-loop navigation, oracle ablation and kidnapping.

    The three closed-loop evaluations run on up to `workers` processes at once (default: one
    per available core); the results do not depend on the number.

    Localization is scored on `test_set` and, if given, also on `perturbed_test_set` (a drive
    with perturbation bursts, reported as `localization_perturbed`).

    The oracle ablation drives with the true rooms as input; given `oracle_sets` (each
    navigation member's datasets, `TrainResult.oracle_sets`), its navigation readout is retrained
    on the true rooms first, each member on its own data (otherwise the model's own readout is
    used).

    Returns (report dict, raw results for figures).
    """
    world = model.world
    out: dict[str, Any] = {}
    raw: dict[str, Any] = {}
    timings: dict[str, float] = {}
    if test_set is not None:
        t = time.perf_counter()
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
    n_runs = cfg.runs_for(world)
    drives: dict[str, Callable[..., ClosedLoopResult]] = {}
    if cfg.kidnap_runs:
        # first: its runs are the longest (a goal reached, the kidnap, another goal), so the
        # others can share the second worker meanwhile
        drives["kidnapping"] = partial(
            closed_loop,
            model,
            cfg.kidnap_runs,
            seed=seed + 2,
            kidnap=True,
            desc="eval: kidnapping",
            **_drive_protocol(cfg),
        )
    drives["navigation"] = partial(
        closed_loop,
        model,
        n_runs,
        seed=seed + 1,
        desc="eval: navigation",
        **_drive_protocol(cfg),
    )
    if cfg.oracle:
        drives["oracle"] = partial(
            _oracle_drive,
            model,
            oracle_sets,
            n_runs,
            seed + 1,
            **_drive_protocol(cfg),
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
        out["navigation_oracle_rooms"]["refit"] = bool(oracle_sets)
        del out["navigation_oracle_rooms"]["closed_loop_localization"]
    if "kidnapping" in results:
        kid, timings["eval_kidnapping"] = results["kidnapping"]
        out["kidnapping"] = {
            **kid.kidnapping_summary(),
            "runs_detail": [dataclasses.asdict(r) for r in kid.runs],
        }
        raw["kidnapping"] = kid
    out["timings"] = timings
    return out, raw


def reproduce(
    world: World,
    out_dir: str | Path,
    cfg: ExperimentConfig,
    n_seeds: int = 1,
    progress: bool = False,
    figures: bool = True,
    ablations: Sequence[str] = (),
    workers: int | None = None,
) -> dict[str, Any]:
    """Run the whole experiment; write report.json, report.md, figures and the model to out_dir.

    `workers`: processes for the recordings and the closed-loop drives of each seed (default:
    one per available core); the results do not depend on it.

    Each variant named in `ablations` (keys of `rcnav.ablations.ABLATIONS`) is trained and
    evaluated too, on the same seeds as the defaults, and compared with them seed by seed.
    """
    # (the ablation table trains and evaluates through this module)
    from rcnav.ablations import ABLATIONS, ablation_row, ablation_totals, run_ablations

    unknown = [a for a in ablations if a not in ABLATIONS]
    if unknown:
        raise ConfigError(
            f"ablations: unknown variant(s) {', '.join(map(repr, unknown))}; "
            f"known: {', '.join(ABLATIONS)}"
        )
    for name in ablations:  # each variant's configuration refused before any work
        try:
            ABLATIONS[name][1](cfg)
        except ConfigError as e:
            raise ConfigError(
                f"ablations: {name!r} does not apply to this configuration: {e}"
            ) from e
    out = Path(out_dir)
    _start_output_dir(out)
    t0 = time.perf_counter()
    per_seed = []
    first: dict[str, Any] = {}
    for k in range(n_seeds):
        scfg = dataclasses.replace(cfg, seed=cfg.seed + k)
        tr = train(
            world,
            scfg,
            progress=progress,
            evaluate_round=partial(_round_eval, cfg=scfg) if cfg.dagger_rounds else None,
            workers=workers,
        )
        rep, raw = evaluate(
            tr.model,
            scfg,
            tr.test_set,
            progress=progress,
            seed=scfg.seed,
            oracle_sets=tr.oracle_sets if scfg.oracle_refit else None,
            perturbed_test_set=tr.test_set_perturbed,
            workers=workers,
        )
        rep["timings"] = {**tr.timings, **rep["timings"]}
        rep["dagger_rounds"] = tr.rounds
        per_seed.append(rep)
        if k == 0:
            first = {"train": tr, "raw": raw}
    report = {
        "world": world.name,
        "world_source": world.source,
        "world_sha256": world.sha256,
        "seed": cfg.seed,
        **per_seed[0],
        "config": cfg.to_dict(),
        "nav_members": cfg.nav_members_for(world),
        "recovery_rounds": cfg.recovery_rounds_for(world),
    }
    if n_seeds > 1:
        keys = {
            "localization.current_accuracy": lambda r: r["localization"]["current_accuracy"],
            "localization.previous_accuracy": lambda r: r["localization"]["previous_accuracy"],
            "navigation.shortest_path_rate": lambda r: (
                r["navigation"]["shortest_path"] / max(r["navigation"]["runs"], 1)
            ),
            "navigation.completion_rate": lambda r: (
                r["navigation"]["completed"] / max(r["navigation"]["runs"], 1)
            ),
            "navigation.runs": lambda r: r["navigation"]["runs"],
            "navigation.collisions": lambda r: r["navigation"]["collisions"],
        }
        report["seeds"] = {
            "seeds": [cfg.seed + k for k in range(n_seeds)],
            "values": {name: [f(r) for r in per_seed] for name, f in keys.items()},
        }
    if ablations:
        baseline = [ablation_row({**r, "seed": cfg.seed + k}) for k, r in enumerate(per_seed)]
        report["ablations_baseline"] = ablation_totals(baseline)
        report["ablations"] = run_ablations(
            world,
            cfg,
            ablations,
            n_seeds=n_seeds,
            progress=progress,
            baseline=baseline,
            workers=workers,
        )
    model_path = first["train"].model.save(out / "model.npz", {"experiment": cfg.to_dict()})
    report["model"] = model_path.name
    report["wall_time_s"] = time.perf_counter() - t0
    if figures:
        report["figures"] = write_figures(out, world, first["train"].model, first["raw"])
    for name in set(FIGURES) - set(report.get("figures", [])):
        (out / name).unlink(missing_ok=True)  # an earlier run's, which this report does not show
    atomic_write_json(out / "report.json", report)
    atomic_write_bytes(out / "report.md", markdown_report(report).encode())
    return report


def _start_output_dir(out: Path) -> None:
    """Create `out`, check that files can be written there (before hours of work), and remove an
    earlier run's report: until this run writes its own (last), the folder holds no finished run."""
    if out.exists() and not out.is_dir():
        raise ConfigError(f"{out}: exists and is not a directory (--out names the output folder)")
    out.mkdir(parents=True, exist_ok=True)
    fd, probe = tempfile.mkstemp(dir=out, prefix=".rcnav-write-check.")
    os.close(fd)
    os.unlink(probe)
    for name in REPORT_FILES:
        (out / name).unlink(missing_ok=True)


def _round_eval(model: RCHC, cfg: ExperimentConfig) -> dict[str, Any]:
    res = closed_loop(
        model,
        cfg.runs_for(model.world),
        seed=cfg.seed + 1,
        **_drive_protocol(cfg),
    ).summary()
    return {k: res[k] for k in ("runs", "completed", "shortest_path", "collisions")}
