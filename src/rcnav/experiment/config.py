"""What one reproduction runs: sizes, protocol and the RC-HC settings, resolved per world."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from rcnav.env.world import World
from rcnav.errors import ConfigError
from rcnav.experiment.closed_loop import WARMUP_DRIVERS
from rcnav.experiment.paper import paper_results
from rcnav.rchc.config import HierarchyConfig
from rcnav.teacher.recording import PAPER_SIZES
from rcnav.teacher.supervisor import SupervisorConfig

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
