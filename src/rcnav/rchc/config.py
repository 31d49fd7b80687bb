"""RC-HC settings: one reservoir module (Table I) and the hierarchy of modules."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from typing import Any, ClassVar

import numpy as np

from rcnav.configio import Range, check_ranges
from rcnav.errors import ConfigError
from rcnav.esn.config import DTYPES, ReservoirConfig


@dataclass(frozen=True)
class ModuleConfig:
    """One reservoir module (Table I); `n_inputs` follows from the world."""

    n_units: int = 400
    """Reservoir units n_r."""
    leak_rate: float = 1.0
    """Leak rate alpha of eq. 1 (1: no leak)."""
    spectral_radius: float = 0.98
    """Largest absolute eigenvalue of W after rescaling."""
    input_density: float = 0.5
    """Fraction of W_in's entries that are +-1 (the rest 0)."""
    input_scaling: float = 1.0
    """Factor on W_in (times the per-input scalings of the navigation inputs)."""
    bias_scaling: float = 0.2
    """Scale of the reservoir's random bias."""
    leak_form: str = "paper"
    """paper: eq. 1 as printed (tanh outside the leak); standard: reservoirpy's form."""
    d_t: int = 5
    """Down-sampling factor: the module updates every d_t control steps."""
    ridge: float = 1e-4
    """Ridge (Tikhonov) factor of the readout's least squares."""
    washout: int = 20
    """Updates at the start of each sequence left out of the readout's fit."""
    dtype: str = "float64"
    """Weights and states: float64 or float32."""
    connectivity: float = 1.0
    """Fraction of W's entries that are non-zero (1: dense, the paper's)."""

    #: each numeric field's allowed values, checked when a configuration is made
    RANGES: ClassVar[dict[str, Range]] = {
        "n_units": (1, 5000),
        "leak_rate": (0, 1, False),
        "spectral_radius": (0, 100),
        "input_density": (0, 1),
        "input_scaling": (-1e6, 1e6),
        "bias_scaling": (0, 1e6),
        "d_t": (1, 1000),
        "ridge": (0, 1e12),
        "washout": (0, 1_000_000),
        "connectivity": (0, 1, False),
    }

    def __post_init__(self) -> None:
        check_ranges(self, self.RANGES)
        if not (isinstance(self.d_t, int) and self.d_t >= 1):
            raise ConfigError(f"d_t: must be an integer >= 1, got {self.d_t!r}")
        if not (self.ridge >= 0 and np.isfinite(self.ridge)):
            raise ConfigError(f"ridge: must be finite and >= 0, got {self.ridge!r}")
        if not (isinstance(self.washout, int) and self.washout >= 0):
            raise ConfigError(f"washout: must be an integer >= 0, got {self.washout!r}")
        self.reservoir_config(1, 0)  # the reservoir's own fields, checked by ReservoirConfig

    def reservoir_config(self, n_inputs: int, seed: int, scaling: Any = None) -> ReservoirConfig:
        """The ReservoirConfig for this module (validates the reservoir fields); `scaling`, one
        factor an input, is multiplied by the module's `input_scaling`."""
        if scaling is not None:
            scaling = tuple(s * self.input_scaling for s in scaling)
        return ReservoirConfig(
            n_inputs=n_inputs,
            n_units=self.n_units,
            leak_rate=self.leak_rate,
            spectral_radius=self.spectral_radius,
            input_density=self.input_density,
            input_scaling=self.input_scaling if scaling is None else scaling,
            bias_scaling=self.bias_scaling,
            leak_form=self.leak_form,
            seed=seed,
            dtype=self.dtype,
            connectivity=self.connectivity,
        )


def _loc_default() -> ModuleConfig:
    """The localization reservoir: Table I's but for its size (docs/decisions.md)."""
    return ModuleConfig(
        n_units=1000,
        leak_rate=0.01,
        input_density=0.3,
        input_scaling=30.0,
        d_t=10,
        spectral_radius=0.98,
        bias_scaling=0.2,
        ridge=1e-4,
        washout=100,
    )


def _nav_default() -> ModuleConfig:
    """The navigation reservoir: Table I's but for its spectral radius and ridge."""
    return ModuleConfig(
        leak_rate=1.0,
        input_density=0.5,
        input_scaling=1.0,
        d_t=5,
        spectral_radius=0.5,
        bias_scaling=0.2,
        ridge=10.0,
        washout=20,
    )


def _memory_default() -> ModuleConfig:
    """The navigation's memory reservoir (not in the paper): slower, larger, sparse."""
    return ModuleConfig(
        n_units=800,
        leak_rate=0.1,
        input_density=0.5,
        input_scaling=1.0,
        d_t=5,
        spectral_radius=0.9,
        bias_scaling=0.2,
        connectivity=0.05,
    )


@dataclass(frozen=True)
class HierarchyConfig:
    """RC-HC settings: the two modules (Table I, but for the 1000-unit localization reservoir:
    see `_loc_default`), the memory reservoir and the navigation input scalings.

    `memory` adds a second, slower reservoir to the navigation module (not in the paper): it
    reads the same input u and the navigation readout reads both, y = W_out [x_nav; x_mem] + b,
    so the controller remembers the last few seconds (a turn begun, the doorway it came through);
    by default its W is sparse (`ModuleConfig.connectivity` 0.05), the largest product made cheap.
    Its d_t must be the navigation's; the navigation's ridge and washout apply (its own must
    stay at ModuleConfig's defaults, unused, or the configuration is refused); its
    `input_scaling` multiplies the same per-input scalings as the navigation's does. None: the
    paper's single navigation reservoir. `room_trace_leak` a > 0 adds R navigation inputs (not in
    the paper), a leaky trace of the previous-room code p, r(n) = (1 - a) r(n - 1) + a p(n) per
    navigation update (scaled like the rooms): on entering a room the previous-room input names
    the room just left, and the trace still holds the one before it for about 1 / a updates, so
    the module knows which way it came through the room before. 0: the paper's input.
    `nav_draw` picks another random draw of the navigation and memory reservoirs for the same
    seed (0: the seed's own; the localization draw is kept). `nav_members` K > 1 makes the
    navigation module the mean of K draws (`nav_draw`, ..., `nav_draw` + K - 1; not in the
    paper): their navigation reservoirs run side by side as one reservoir of K blocks (W
    block-diagonal, W_in and b stacked), their memory reservoirs likewise, each draw's readout
    W_k reads only its own blocks' states x_k, and y = (1 / K) sum_k (W_k x_k + b_k).
    """

    loc: ModuleConfig = field(default_factory=_loc_default)
    """The localization module: sensors -> current and previous room."""
    nav: ModuleConfig = field(default_factory=_nav_default)
    """The navigation module: sensors, rooms and goal -> wheel speeds."""
    memory: ModuleConfig | None = field(default_factory=_memory_default)
    """A slower reservoir beside the navigation's, read by the same readout; none: the paper's."""
    sensor_scaling: float = 3.0
    """Input scaling of the 8 sensors in the navigation input."""
    room_scaling: float = 1.0
    """Input scaling of the predicted rooms (and their trace) in the navigation input."""
    goal_scaling: float = 3.0
    """Input scaling of the goal room (one-hot +-1) in the navigation input."""
    room_trace_leak: float = 0.05
    """Leak a of the trace of the previous-room code among the navigation inputs; 0: none."""
    previous_room_input: bool = True
    """The navigation reads the predicted previous room (the paper's); false: its code (and so
    its trace) is zero, though the localization module still predicts it."""
    seed: int = 0
    """Seed of the reservoirs' random weights."""
    nav_draw: int = 0
    """Which draw of the navigation and memory reservoirs for the same seed (0: the seed's)."""
    nav_members: int = 1
    """Navigation draws side by side whose commands are averaged."""

    #: each numeric field's allowed values, checked when a configuration is made
    RANGES: ClassVar[dict[str, Range]] = {
        "sensor_scaling": (-1e6, 1e6),
        "room_scaling": (-1e6, 1e6),
        "goal_scaling": (-1e6, 1e6),
        "room_trace_leak": (0, 1),
        "seed": (0, 2**63 - 1),
        "nav_draw": (0, 1_000_000),
        "nav_members": (1, 16),
    }

    def __post_init__(self) -> None:
        check_ranges(self, self.RANGES)
        for name in ("sensor_scaling", "room_scaling", "goal_scaling"):
            v = getattr(self, name)
            if not np.isfinite(v):
                raise ConfigError(f"HierarchyConfig.{name}: must be finite, got {v!r}")
        if not (np.isfinite(self.room_trace_leak) and 0 <= self.room_trace_leak <= 1):
            raise ConfigError(
                "HierarchyConfig.room_trace_leak: must be in [0, 1] (0: no trace), got "
                f"{self.room_trace_leak!r}"
            )
        if not isinstance(self.previous_room_input, bool):
            raise ConfigError(
                "HierarchyConfig.previous_room_input: must be true or false, got "
                f"{self.previous_room_input!r}"
            )
        for name in ("nav_draw", "seed"):
            v = getattr(self, name)
            if not (isinstance(v, int | np.integer) and not isinstance(v, bool) and v >= 0):
                raise ConfigError(f"HierarchyConfig.{name}: must be an integer >= 0, got {v!r}")
        if not (isinstance(self.nav_members, int) and self.nav_members >= 1):
            raise ConfigError(
                f"HierarchyConfig.nav_members: must be an integer >= 1, got {self.nav_members!r}"
            )
        if self.memory is not None and self.memory.d_t != self.nav.d_t:
            raise ConfigError(
                f"HierarchyConfig.memory.d_t: must equal nav.d_t ({self.nav.d_t}), "
                f"got {self.memory.d_t}"
            )
        if self.memory is not None:
            unused = ModuleConfig()
            for name in ("ridge", "washout"):
                if getattr(self.memory, name) != getattr(unused, name):
                    raise ConfigError(
                        f"HierarchyConfig.memory.{name}: not used (the navigation's {name} "
                        f"applies to the joint readout: set nav.{name}); leave it at "
                        f"{getattr(unused, name)!r}, got {getattr(self.memory, name)!r}"
                    )

    def with_memory_units(self, units: int) -> HierarchyConfig:
        """The memory reservoir resized to `units`, a sparse W keeping its expected connections a
        unit (a dense one stays dense). ConfigError without a memory reservoir."""
        mem = self.memory
        if mem is None:
            raise ConfigError(
                f"memory_units: {units} set, but hierarchy.memory is none (no memory reservoir "
                "to size)"
            )
        if isinstance(units, bool) or not isinstance(units, int | np.integer) or units < 1:
            raise ConfigError(f"memory_units: must be a positive integer, got {units!r}")
        c = mem.connectivity
        if c < 1:
            c = min(1.0, c * (mem.n_units / units))
        return dataclasses.replace(
            self, memory=dataclasses.replace(mem, n_units=int(units), connectivity=c)
        )

    def with_dtype(self, dtype: str) -> HierarchyConfig:
        """Every reservoir (localization, navigation, memory) in `dtype` ("float64", "float32")."""
        if dtype not in DTYPES:
            raise ConfigError(f"dtype: must be one of {tuple(DTYPES)}, got {dtype!r}")
        memory = None if self.memory is None else dataclasses.replace(self.memory, dtype=dtype)
        return dataclasses.replace(
            self,
            loc=dataclasses.replace(self.loc, dtype=dtype),
            nav=dataclasses.replace(self.nav, dtype=dtype),
            memory=memory,
        )

    def to_dict(self) -> dict[str, Any]:
        """JSON-able dict."""
        return dataclasses.asdict(self)

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> HierarchyConfig:
        """Inverse of to_dict."""
        d = dict(d)
        memory = d.pop("memory", None)
        d.setdefault("room_trace_leak", 0.0)  # saved before the trace existed
        return cls(
            loc=ModuleConfig(**d.pop("loc")),
            nav=ModuleConfig(**d.pop("nav")),
            memory=None if memory is None else ModuleConfig(**memory),
            **d,
        )
