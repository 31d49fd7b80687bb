"""What one reproduction runs: sizes, protocol and the RC-HC settings, resolved per world."""

from __future__ import annotations

import dataclasses
import os
import tomllib
from dataclasses import dataclass, field
from importlib import resources
from typing import Any, ClassVar

import numpy as np

from rcnav.configio import Range, check_ranges, from_mapping, set_path
from rcnav.env.task import KIDNAP_PROTOCOLS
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
#: upper bounds of the sizes a configuration accepts
MAX_SAMPLES, MAX_ROBOTS = 20_000_000, 1024
#: the named configurations in `experiment/presets/`
PRESETS = ("rcnav", "paper")
#: the sizes of a smoke-sized run (`ExperimentConfig.quick`, `--quick`)
QUICK: dict[str, Any] = {
    "loc_samples": 40_000,
    "nav_samples": 20_000,
    "test_samples": 8_000,
    "robots": 16,
    "start_samples": 8_000,
    "recovery_samples": 8_000,
    "later_recovery_samples": 6_000,
    "recovery_robots": 2,
    "nav_runs": 8,
    "kidnap_runs": 2,
    "any_start_runs": 4,
    "oracle": False,
}
#: the fewest control steps a recording gives each of its robots
MIN_STEPS_A_ROBOT = 20


def _many_routes(world: World) -> bool:
    """Whether `world` has more than `ONE_MEMBER_ROUTES` routes between goal rooms."""
    return len(world.routes) > ONE_MEMBER_ROUTES


@dataclass(frozen=True)
class ExperimentConfig:
    """Sizes and protocol of one reproduction; `resolve(world)` gives what is actually run.

    A field that reads None ("auto" in TOML) is chosen per world by `resolve`. Why each default
    departs from the paper, with the evidence: docs/decisions.md.
    """

    loc_samples: int = 2 * PAPER_SIZES["loc_train"]
    """Control steps of supervisor driving recorded for the localization readout."""
    nav_samples: int | None = None
    """Control steps recorded for the navigation readout; auto: 100 a cm of the routes between
    goal rooms, to 20,000, at least the paper's 100,000."""
    test_samples: int = PAPER_SIZES["loc_test"]
    """Control steps of each held-out localization test drive (one plain, one with bursts)."""
    robots: int = 32
    """Robots recorded side by side in the localization data and the fresh-start drives."""
    nav_robots: int = 0
    """Robots recorded side by side in the navigation data; 0: `robots`."""
    scale_nav_ridge: bool = True
    """Read `hierarchy.nav.ridge` as per 100,000 navigation samples (resolved to the total)."""
    start_samples: int = 30_000
    """Control steps of short supervisor drives from fresh starts in goal rooms, added to the
    navigation data; 0: none."""
    recovery_rounds: int | None = None
    """Rounds in which the controller drives and the supervisor recovers, each followed by a
    refit; auto: 2 in worlds of more than 6 routes between goal rooms, else 1."""
    recovery_samples: int | None = None
    """Control steps of the first recovery round; auto: 30,000 a route between goal rooms."""
    later_recovery_samples: int | None = None
    """Control steps of each recovery round after the first; auto: the first round's."""
    recovery_robots: int = 16
    """Robots driving side by side in a recovery round."""
    recovery_steps: tuple[int, int, int, int] = (50, 300, 100, 400)
    """A recovery round's turns: the controller drives U[a, b] steps, the supervisor U[c, d]."""
    nav_members: int | None = None
    """Navigation reservoir draws whose commands are averaged, each trained on its own data;
    auto: 2 in worlds of more than 6 routes between goal rooms, else 1."""
    member_nav_data: bool = True
    """Each navigation member after the first records a navigation dataset of its own."""
    nav_runs: int = 0
    """Scored closed-loop navigation runs; 0: the paper's count (63 in E1, 23 in E2), else 10 a
    route."""
    kidnap_runs: int = 12
    """Scored kidnapping runs of each protocol (Fig. 6c); 0: none."""
    any_start_runs: int | None = None
    """Scored runs of the drive from any room (intermediate ones included) to the goal rooms;
    auto: one a (start room, other goal room) pair; 0: none."""
    kidnap_protocols: tuple[str, ...] | None = None
    """Kidnapping drives: paper (put down in another goal room, Fig. 6c; needs three goal
    rooms), random (any room); auto: both where the world has three goal rooms, else random."""
    oracle: bool = True
    """Also drive with the true rooms as the navigation's input (the oracle ablation)."""
    warmup: str = "supervisor"
    """Who drives each closed-loop drive's unscored warm-up segment: supervisor or controller."""
    hierarchy: HierarchyConfig = field(default_factory=HierarchyConfig)
    """The RC-HC model: the localization, navigation and memory reservoirs and their inputs."""
    supervisor: SupervisorConfig = field(default_factory=SupervisorConfig)
    """The supervisor of the navigation data, the fresh starts and the recovery rounds."""
    loc_supervisor: SupervisorConfig | None = None
    """The supervisor of the localization data and the test drives; none: `supervisor`."""
    perturb: bool = True
    """Perturbation bursts in the recorded demonstrations (masked out of the targets)."""
    seed: int = 0
    """Root of the seed tree: datasets, reservoirs and closed-loop drives."""

    #: each numeric field's allowed values, checked when a configuration is made
    RANGES: ClassVar[dict[str, Range]] = {
        "loc_samples": (1, MAX_SAMPLES),
        "nav_samples": (1, MAX_SAMPLES),
        "test_samples": (1, MAX_SAMPLES),
        "robots": (1, MAX_ROBOTS),
        "nav_robots": (0, MAX_ROBOTS),
        "start_samples": (0, MAX_SAMPLES),
        "recovery_rounds": (0, 20),
        "recovery_samples": (1, MAX_SAMPLES),
        "later_recovery_samples": (1, MAX_SAMPLES),
        "recovery_robots": (1, MAX_ROBOTS),
        "nav_members": (1, 16),
        "nav_runs": (0, 100_000),
        "kidnap_runs": (0, 100_000),
        "any_start_runs": (0, 100_000),
        "seed": (0, 2**63 - 1),
    }

    def __post_init__(self) -> None:
        check_ranges(self, self.RANGES)
        for name in ("nav_samples", "recovery_samples", "later_recovery_samples"):
            v = getattr(self, name)
            if v is not None and not (isinstance(v, int) and not isinstance(v, bool) and v >= 1):
                raise ConfigError(
                    f"ExperimentConfig.{name}: must be a positive integer or None, got {v!r}"
                )
        for name in ("loc_samples", "test_samples", "robots", "recovery_robots"):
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
        kp = self.kidnap_protocols
        if kp is not None and not (
            isinstance(kp, tuple)
            and kp
            and len(set(kp)) == len(kp)
            and all(p in KIDNAP_PROTOCOLS for p in kp)
        ):
            raise ConfigError(
                f"ExperimentConfig.kidnap_protocols: one or more of {KIDNAP_PROTOCOLS}, each once, "
                f"got {kp!r}"
            )
        if self.any_start_runs is not None:
            v = self.any_start_runs
            if not (isinstance(v, int | np.integer) and not isinstance(v, bool) and v >= 0):
                raise ConfigError(
                    f"ExperimentConfig.any_start_runs: must be an integer >= 0 or auto, got {v!r}"
                )
        for name in ("nav_robots", "nav_runs", "kidnap_runs", "start_samples", "seed"):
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
        if self.hierarchy.nav_members not in (1, m):
            raise ConfigError(
                "ExperimentConfig.hierarchy.nav_members: leave it 1 and set "
                "ExperimentConfig.nav_members (the experiment's navigation members)"
            )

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
        return cls(**{**QUICK, **kw})

    def with_quick_sizes(self) -> ExperimentConfig:
        """This configuration at `quick()`'s sizes (what it turns off stays off)."""
        sizes = {
            k: v for k, v in QUICK.items() if not (k == "start_samples" and not self.start_samples)
        }
        return dataclasses.replace(self, **sizes)

    @classmethod
    def preset(cls, name: str) -> ExperimentConfig:
        """A named configuration shipped with rcnav: "rcnav" (the defaults) or "paper"."""
        if name not in PRESETS:
            raise ConfigError(f"--preset: unknown preset {name!r} (presets: {', '.join(PRESETS)})")
        path = resources.files("rcnav.experiment") / "presets" / f"{name}.toml"
        return from_mapping(
            cls(), tomllib.loads(path.read_text(encoding="utf-8")), f"preset {name}"
        )

    @property
    def is_resolved(self) -> bool:
        """Whether every per-world choice is made (`resolve` returns it unchanged)."""
        auto = (
            "nav_samples",
            "recovery_rounds",
            "recovery_samples",
            "later_recovery_samples",
            "any_start_runs",
            "kidnap_protocols",
        )
        return (
            all(getattr(self, n) is not None for n in (*auto, "nav_members", "loc_supervisor"))
            and not self.scale_nav_ridge
            and self.nav_runs > 0
            and self.hierarchy.nav_members == self.nav_members
            and self.hierarchy.seed == self.seed
        )

    def resolve(self, world: World) -> ExperimentConfig:
        """What is run in `world`: every auto field chosen, the navigation
        ridge scaled to the navigation samples, the seed passed to the hierarchy."""
        if self.is_resolved:
            return self
        rounds = self.recovery_rounds
        if rounds is None:
            rounds = 2 if _many_routes(world) else 1
        first = self.recovery_samples
        if first is None:
            first = RECOVERY_SAMPLES_PER_ROUTE * len(world.routes)
            self._check_recovery_steps(first, "recovery_samples")
        members = self.nav_members or (2 if _many_routes(world) else 1)
        nav_samples = self.nav_samples or _auto_nav_samples(world)
        h = self.hierarchy
        if self.scale_nav_ridge:
            ridge = h.nav.ridge * nav_samples / PAPER_SIZES["nav_train"]
            h = dataclasses.replace(h, nav=dataclasses.replace(h.nav, ridge=ridge))
        runs = self.nav_runs or paper_results(world.name, world.sha256).get(
            "runs", 10 * len(world.routes)
        )
        out = dataclasses.replace(
            self,
            nav_samples=nav_samples,
            recovery_rounds=rounds,
            recovery_samples=first,
            later_recovery_samples=self.later_recovery_samples or first,
            nav_members=members,
            scale_nav_ridge=False,
            nav_runs=runs,
            kidnap_protocols=self._kidnap_protocols(world),
            any_start_runs=(
                self.any_start_runs
                if self.any_start_runs is not None
                else world.n_rooms * len(world.goal_rooms) - len(world.goal_rooms)
            ),
            loc_supervisor=self.loc_supervisor or self.supervisor,
            hierarchy=dataclasses.replace(h, nav_members=members, seed=self.seed),
        )
        out.check_resources()
        return out

    def _kidnap_protocols(self, world: World) -> tuple[str, ...]:
        """The kidnapping protocols run in `world`; the paper's is refused without a third goal
        room to move the robot to."""
        if self.kidnap_protocols is None:
            return KIDNAP_PROTOCOLS if len(world.goal_rooms) >= 3 else ("random",)
        if "paper" in self.kidnap_protocols and self.kidnap_runs and len(world.goal_rooms) < 3:
            raise ConfigError(
                f"ExperimentConfig.kidnap_protocols: 'paper' needs three goal rooms (the goal, "
                f"where the run began, a third to move the robot to); world {world.name!r} has "
                f"{len(world.goal_rooms)}"
            )
        return self.kidnap_protocols

    def check_resources(self) -> None:
        """Refuse, naming the fields, a resolved configuration whose recordings leave a robot
        too few steps or whose largest arrays would not fit in this machine's memory."""
        nav_robots = self.nav_robots or self.robots
        for samples, robots, n, k in (
            ("loc_samples", "robots", self.loc_samples, self.robots),
            ("nav_samples", "nav_robots", self.nav_samples, nav_robots),
            ("start_samples", "robots", self.start_samples, self.robots),
        ):
            if n and n // k < MIN_STEPS_A_ROBOT:
                raise ConfigError(
                    f"ExperimentConfig.{samples} / {robots}: {n} samples give each of {k} "
                    f"robots {n // k} steps, fewer than {MIN_STEPS_A_ROBOT}"
                )
        need = self.memory_estimate()
        field, most = max(need.items(), key=lambda kv: kv[1])
        have = physical_memory()
        if have and most > 0.8 * have:
            raise ConfigError(
                f"ExperimentConfig.{field}: needs about {most / 2**30:.1f} GiB of memory, more "
                f"than this machine can give ({have / 2**30:.1f} GiB in all)"
            )

    def memory_estimate(self) -> dict[str, float]:
        """Bytes of the largest arrays of each stage, by the fields that size them."""
        h = self.hierarchy
        item = {"loc": h.loc, "nav": h.nav}
        mem_units = 0 if h.memory is None else h.memory.n_units
        per_sample = 200.0  # a recording's arrays, a sample
        loc = self.loc_samples / h.loc.d_t * h.loc.n_units * _itemsize(item["loc"].dtype)
        feats = (h.nav.n_units + mem_units) * (self.nav_members or 1)
        nav = self.nav_samples / h.nav.d_t * feats * _itemsize(h.nav.dtype)
        data = per_sample * (self.loc_samples + 3 * self.nav_samples + self.start_samples)
        return {
            "loc_samples x hierarchy.loc.n_units": loc + data,
            "nav_samples x the navigation's units (nav, memory, members)": nav + data,
        }

    def to_dict(self) -> dict[str, Any]:
        """JSON-able dict."""
        return dataclasses.asdict(self)


def _itemsize(dtype: str) -> int:
    return np.dtype(dtype).itemsize


def physical_memory() -> int:
    """This machine's memory in bytes (0 where the system does not say)."""
    try:
        return os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES")
    except (ValueError, OSError, AttributeError):
        return 0


def _auto_nav_samples(world: World) -> int:
    """100 navigation samples a cm of the routes between goal rooms, to the nearest 20,000, at
    least the paper's 100,000 (its density in E1, whose six routes measure about 1,000 cm)."""
    length = sum(world.path_length(world.route(a, b)) for a, b in world.routes)
    return max(PAPER_SIZES["nav_train"], int(round(100 * length / 20_000)) * 20_000)


def _positive(text: str, where: str) -> int:
    try:
        return int(text)
    except ValueError:
        raise ConfigError(f"{where}: expected an integer, got {text!r}") from None


#: settings that are not one field but edit several: name -> (cfg, text) -> cfg
SHORTCUTS = {
    "dtype": lambda cfg, text: dataclasses.replace(cfg, hierarchy=cfg.hierarchy.with_dtype(text)),
    "memory_units": lambda cfg, text: dataclasses.replace(
        cfg, hierarchy=cfg.hierarchy.with_memory_units(_positive(text, "memory_units"))
    ),
}


def set_setting(cfg: ExperimentConfig, path: str, text: str, source: str = "--set"):
    """`cfg` with `path` set from `text`: a dotted field (`configio.set_path`) or one of the
    `SHORTCUTS` (`dtype`: every reservoir; `memory_units`: the memory reservoir's size, its
    connections a unit kept)."""
    if path in SHORTCUTS:
        return SHORTCUTS[path](cfg, str(text))
    return set_path(cfg, path, text, source=source)
