"""RC-HC: the localization and navigation reservoirs, their two-stage training, and the controller.

Timing (control steps of 32 ms, t = 0, 1, ...): the localization reservoir consumes the readings of
every step with t % d_loc == d_loc - 1 (decimation by d_loc = 10) and its winner-take-all outputs
are held until its next update; the navigation reservoir consumes u = [sensors, predicted current
room, predicted previous room, goal] at every t % d_nav == d_nav - 1 (d_nav = 5) and its wheel
speeds are applied from that step on, for d_nav steps. By default a slower memory reservoir
(800 units, leak 0.1, not in the paper) reads the same u at the same steps and the navigation
readout reads both: y = W_out [x_nav; x_mem] + b. By default u also holds, after the rooms, a
trace of the predicted previous room p, r(n) = (1 - a) r(n - 1) + a p(n) at every navigation
update n (a = 0.05, r = 0 at the start; not in the paper). Before the first localization update
the predicted rooms are all zeros. Training uses exactly these samples and this causal hold, so
the closed loop sees what the readouts were fitted on.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from rcnav.env.robot import RobotParams, SensorParams
from rcnav.env.world import World, check_world_stamp
from rcnav.errors import ConfigError, FileFormatError
from rcnav.esn.readout import Readout, RidgeAccumulator, group_argmax, winner_take_all
from rcnav.esn.resample import downsample
from rcnav.esn.reservoir import Reservoir, load_modules, save_modules
from rcnav.fileio import npz_path
from rcnav.parallel import one_blas_thread
from rcnav.rchc.config import HierarchyConfig
from rcnav.rchc.fitting import NavigationFit
from rcnav.seeds import SeedTree
from rcnav.teacher.recording import Dataset, is_number

MODEL_FORMAT = "rc-hc"
#: The model's file in a directory given as the model (as `reproduce` writes it).
MODEL_FILE = "model.npz"
# wheel speed limit of models and datasets saved without one
DEFAULT_MAX_SPEED = RobotParams().max_speed


def one_hot_pm(ids: np.ndarray, choices: np.ndarray) -> np.ndarray:
    """+1 at the position of each id in `choices`, -1 elsewhere: (...,) -> (..., len(choices)).

    An id not in `choices` (0: undefined) gives an all -1 row.
    """
    ids = np.asarray(ids)
    return np.where(ids[..., None] == np.asarray(choices), 1.0, -1.0)


@dataclass(eq=False)
class RCHC:
    """A trained (or untrained) RC-HC model for one world."""

    world: World
    config: HierarchyConfig
    loc: Reservoir
    nav: Reservoir
    loc_readout: Readout | None = None
    nav_readout: Readout | None = None
    info: dict[str, Any] = field(default_factory=dict)
    mem: Reservoir | None = None

    @classmethod
    def side_by_side(cls, members: Sequence[RCHC]) -> RCHC:
        """The navigation members' mean (`HierarchyConfig.nav_members`) as one model.

        `members`: trained single-draw models of the same seed, with the same localization
        module, of draws `nav_draw`, `nav_draw` + 1, ... (each trained on data of its own).
        """
        first = members[0]
        config = dataclasses.replace(first.config, nav_members=len(members))
        for k, m in enumerate(members):
            if m.config != dataclasses.replace(
                config, nav_draw=first.config.nav_draw + k, nav_members=1
            ):
                raise ConfigError(
                    f"side_by_side: member {k} is not draw {first.config.nav_draw + k} with the "
                    "first member's settings"
                )
            if not (
                np.array_equal(m.loc.W, first.loc.W)
                and np.array_equal(
                    m._readout(m.loc_readout, "localization").W_out,
                    first._readout(first.loc_readout, "localization").W_out,
                )
            ):
                raise ConfigError(f"side_by_side: member {k} has another localization module")
        nav = stacked_reservoirs([m.nav for m in members])
        mem = None if first.mem is None else stacked_reservoirs([m.mem for m in members])
        model = dataclasses.replace(first, config=config, nav=nav, mem=mem, info=dict(first.info))
        model.nav_readout = model._mean_readout(
            [m._readout(m.nav_readout, "navigation") for m in members]
        )
        return model

    @classmethod
    def create(cls, world: World, config: HierarchyConfig | None = None) -> RCHC:
        """Fresh random reservoirs sized for `world` (no readouts yet)."""
        config = config or HierarchyConfig()
        seed_loc = SeedTree(config.seed).child("reservoir", "localization").integer()
        loc = Reservoir(config.loc.reservoir_config(world_sensor_count(), seed_loc))
        nav, mem = _navigation_reservoirs(world, config)
        return cls(world, config, loc, nav, mem=mem)

    def redraw_navigation(self, draw: int) -> RCHC:
        """This model with draw `draw` (the first of its members) of the navigation (+ memory)
        reservoirs, untrained."""
        config = dataclasses.replace(self.config, nav_draw=draw)
        nav, mem = _navigation_reservoirs(self.world, config)
        return dataclasses.replace(
            self, config=config, nav=nav, mem=mem, nav_readout=None, info=dict(self.info)
        )

    @property
    def room_groups(self) -> tuple[int, int]:
        """Winner-take-all group sizes of the localization readout (current, previous)."""
        return (self.world.n_rooms, self.world.n_rooms)

    # ---- localization ----
    def loc_targets(self, room: np.ndarray, prev_room: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Targets (..., 2R) in {-1, +1} and a per-output mask (False: previous room undefined)."""
        ids = self.world.room_ids
        Y = np.concatenate([one_hot_pm(room, ids), one_hot_pm(prev_room, ids)], axis=-1)
        R = self.world.n_rooms
        mask = np.ones(Y.shape, dtype=bool)
        mask[..., R:] = (np.asarray(prev_room) > 0)[..., None]
        return Y, mask

    def loc_inputs(self, sensors: np.ndarray) -> np.ndarray:
        """Sensors (B, T, 8) -> the localization rate samples (B, T // d_loc, 8)."""
        d = self.config.loc.d_t
        return downsample(sensors, d, axis=1)

    def loc_outputs(self, sensors: np.ndarray) -> np.ndarray:
        """Raw localization readout outputs (B, T // d_loc, 2R) for full-rate sensors (B, T, 8)."""
        states = self.loc.run(self.loc_inputs(sensors))
        return self._readout(self.loc_readout, "localization").predict(states)

    def predict_rooms(self, sensors: np.ndarray) -> np.ndarray:
        """Predicted (current, previous) room ids (B, T // d_loc, 2) for sensors (B, T, 8)."""
        idx = group_argmax(self.loc_outputs(sensors), self.room_groups)
        return self.world.room_ids[idx]

    def held_loc(self, sensors: np.ndarray) -> np.ndarray:
        """Winner-take-all localization outputs at full rate with the causal hold, (B, T, 2R)."""
        d = self.config.loc.d_t
        B, T = sensors.shape[:2]
        wta = winner_take_all(self.loc_outputs(sensors), self.room_groups)
        out = np.zeros((B, T, wta.shape[-1]))
        t = np.arange(T)
        j = (t - (d - 1)) // d
        ok = j >= 0
        out[:, ok] = wta[:, j[ok]]
        return out

    @one_blas_thread
    def fit_localization(self, datasets: Sequence[Dataset]) -> dict:
        """Train the localization readout on datasets (states from the zero state, washout)."""
        cfg = self.config.loc
        acc = RidgeAccumulator(self.loc.n_units, 2 * self.world.n_rooms)
        d = cfg.d_t
        for data in datasets:
            states = self.loc.run(self.loc_inputs(data.sensors))
            n = states.shape[1]
            room, prev = (downsample(a, d, axis=1)[:, :n] for a in (data.room, data.prev_room))
            Y, mask = self.loc_targets(room, prev)
            acc.add(states, Y, mask=mask, washout=min(cfg.washout, max(n - 1, 0)))
        self.loc_readout = acc.solve(cfg.ridge)
        return {"samples": int(acc.n_rows)}

    # ---- navigation ----
    def nav_inputs(self, sensors: np.ndarray, loc: np.ndarray, goal: np.ndarray) -> np.ndarray:
        """u = [sensors, rooms (from `nav_rooms`), goal one-hot +-1] (..., n_nav) at any rate."""
        return np.concatenate([sensors, loc, one_hot_pm(goal, self.world.goal_rooms)], axis=-1)

    @property
    def trace_inputs(self) -> int:
        """Navigation inputs of the previous-room trace: R, or 0 without it."""
        return trace_size(self.world, self.config)

    def room_code(self, loc: np.ndarray) -> np.ndarray:
        """The (current, previous) room codes (..., 2R) as the navigation reads them: the
        previous room's zeroed without `previous_room_input`."""
        if self.config.previous_room_input:
            return loc
        out = np.array(loc, dtype=np.float64, copy=True)
        out[..., self.world.n_rooms :] = 0.0
        return out

    def nav_rooms(self, loc: np.ndarray) -> np.ndarray:
        """Room inputs at the navigation updates: codes (B, N, 2R) -> (B, N, 2R + trace_inputs).

        The trace starts at zero and follows `trace_step` over the N updates of each sequence.
        """
        loc = self.room_code(loc)
        if not self.trace_inputs:
            return loc
        R = self.world.n_rooms
        prev = loc[..., R : 2 * R]
        trace = np.empty_like(prev)
        r = np.zeros_like(prev[:, 0])
        for n in range(prev.shape[1]):
            r = trace_step(r, prev[:, n], self.config.room_trace_leak)
            trace[:, n] = r
        return np.concatenate([loc, trace], axis=-1)

    @property
    def nav_features(self) -> int:
        """Features the navigation readout reads: the navigation (+ memory) reservoir units."""
        return self.nav.n_units + (0 if self.mem is None else self.mem.n_units)

    def nav_states(self, u: np.ndarray) -> np.ndarray:
        """[x_nav; x_mem] (B, T, nav_features) for navigation-rate inputs u (B, T, n_nav)."""
        x = self.nav.run(u)
        if self.mem is None:
            return x
        return np.concatenate([x, self.mem.run(u)], axis=-1)

    def fit_navigation(
        self,
        datasets: Sequence[Dataset],
        oracle: bool = False,
        features: Mapping[Dataset, np.ndarray] | None = None,
    ) -> dict:
        """Train the navigation readout on the localization module's own predictions.

        Targets are the supervisor's commands / max speed at the navigation samples; perturbed
        steps are masked out of the targets (their inputs still drive the reservoir). With
        `oracle`, the true rooms replace the predicted ones. `features`: as in
        `NavigationFit.add`. To add data later without recomputing, keep a `NavigationFit`.
        """
        fit = NavigationFit(self, oracle)
        fit.add(datasets, features)
        return fit.solve()

    def set_navigation_readout(self, accs: Sequence[RidgeAccumulator], first: Dataset) -> None:
        """The navigation readout from each member's sums (`first`: the data's speed scale)."""
        self.nav_readout = self._mean_readout([a.solve(self.config.nav.ridge) for a in accs])
        self.info["max_speed"] = self.dataset_max_speed(first)

    def member_columns(self) -> list[np.ndarray]:
        """The columns of [x_nav; x_mem] that each navigation member's readout reads."""
        K = self.config.nav_members
        n, n_mem = self.nav.n_units // K, 0 if self.mem is None else self.mem.n_units // K
        return [
            np.r_[k * n : (k + 1) * n, self.nav.n_units + np.arange(k * n_mem, (k + 1) * n_mem)]
            for k in range(K)
        ]

    def _mean_readout(self, readouts: Sequence[Readout]) -> Readout:
        """One readout of all the states for the members' readouts: y = (1 / K) sum_k y_k."""
        if len(readouts) == 1:
            return readouts[0]
        K = len(readouts)
        W = np.zeros((readouts[0].n_outputs, self.nav_features))
        for cols, ro in zip(self.member_columns(), readouts, strict=True):
            W[:, cols] = ro.W_out / K
        return Readout(W, sum(ro.bias for ro in readouts) / K, readouts[0].ridge)

    def fit_navigation_members(
        self, member_sets: Sequence[Sequence[Dataset]], oracle: bool = False
    ) -> None:
        """Fit each navigation member on data of its own: member k on `member_sets[k]`.

        The readout is the one `side_by_side` gives for the members trained apart on their data,
        bit for bit.
        """
        K = self.config.nav_members
        if len(member_sets) != K:
            raise ConfigError(
                f"fit_navigation_members: {len(member_sets)} dataset lists for {K} members"
            )
        accs = []
        for k, sets in enumerate(member_sets):
            fit = NavigationFit(self._member(k) if K > 1 else self, oracle)
            fit.add(sets)
            accs.append(fit.accs[0])
        self.set_navigation_readout(accs, member_sets[0][0])

    def _member(self, k: int) -> RCHC:
        """Navigation member k alone, untrained: the reservoirs `side_by_side` took from it
        (their configs keep the first member's seed)."""
        K = self.config.nav_members
        config = dataclasses.replace(self.config, nav_draw=self.config.nav_draw + k, nav_members=1)
        mem = None if self.mem is None else _block(self.mem, k, K)
        return dataclasses.replace(
            self, config=config, nav=_block(self.nav, k, K), mem=mem, nav_readout=None, info={}
        )

    def copy(self) -> RCHC:
        """A copy whose readouts and info change apart from this model's; same reservoirs."""
        return dataclasses.replace(self, info=dict(self.info))

    def true_loc(self, room: np.ndarray, prev_room: np.ndarray) -> np.ndarray:
        """Ground-truth room code (..., 2R) in the localization output format (oracle input)."""
        ids = self.world.room_ids
        return np.concatenate([one_hot_pm(room, ids), one_hot_pm(prev_room, ids)], axis=-1)

    @staticmethod
    def dataset_max_speed(data: Dataset) -> float:
        """The wheel speed a dataset's commands are scaled by (its robot's)."""
        return float(data.meta.get("robot", {}).get("max_speed", DEFAULT_MAX_SPEED))

    def _readout(self, ro: Readout | None, name: str) -> Readout:
        if ro is None:
            raise ConfigError(f"the {name} module is not trained yet")
        return ro

    # ---- persistence ----
    def save(self, path: str | Path, extra: dict[str, Any] | None = None) -> Path:
        """Save both modules and the settings as one `.npz` + JSON bundle."""
        meta = {
            "format": MODEL_FORMAT,
            "world": {
                "name": self.world.name,
                "source": self.world.source,
                "sha256": self.world.sha256,
            },
            "config": self.config.to_dict(),
            "info": self.info,
            **(extra or {}),
        }
        nav_ro = self._readout(self.nav_readout, "navigation")
        modules = {"localization": (self.loc, self._readout(self.loc_readout, "localization"))}
        n = self.nav.n_units
        if self.mem is None:
            modules["navigation"] = (self.nav, nav_ro)
        else:
            # the joint readout is stored as its two column blocks (the bias with the first)
            W = nav_ro.W_out
            modules["navigation"] = (self.nav, Readout(W[:, :n], nav_ro.bias, nav_ro.ridge))
            modules["memory"] = (
                self.mem,
                Readout(W[:, n:], np.zeros_like(nav_ro.bias), nav_ro.ridge),
            )
        return save_modules(path, modules, meta)

    @classmethod
    def load(cls, path: str | Path, world: World) -> RCHC:
        """Load a saved model (its `.npz`, or a directory holding `MODEL_FILE`); the world must be
        the one it was trained in (hash checked)."""
        given = Path(path)
        if given.is_dir():
            path = given / MODEL_FILE
            if not Path(path).is_file():
                raise FileFormatError(f"{given}: directory holds no saved model ({MODEL_FILE})")
        elif not given.exists() and not npz_path(given).exists():
            raise FileFormatError(f"{given}: no such model directory or file")
        modules, meta = load_modules(path)
        if meta.get("format") != MODEL_FORMAT:
            raise FileFormatError(
                f"{path}: field 'extra.format' is {meta.get('format')!r}, expected {MODEL_FORMAT!r}"
            )
        for name in ("localization", "navigation"):
            if name not in modules:
                raise FileFormatError(f"{path}: module '{name}' is missing")
        check_world_stamp(meta.get("world", {}), world, str(path), "trained")
        try:
            config = HierarchyConfig.from_dict(meta["config"])
        except (KeyError, TypeError, ValueError, ConfigError) as e:
            raise FileFormatError(f"{path}: field 'config' is invalid ({e})") from None
        loc, loc_ro = modules["localization"]
        nav, nav_ro = modules["navigation"]
        R, G = world.n_rooms, len(world.goal_rooms)
        n_nav = world_sensor_count() + 2 * R + trace_size(world, config) + G
        if loc_ro.n_outputs != 2 * R or nav.n_inputs != n_nav:
            raise FileFormatError(f"{path}: module sizes do not fit world {world.name!r}")
        if nav.n_units != config.nav_members * config.nav.n_units:
            raise FileFormatError(
                f"{path}: module 'navigation' has {nav.n_units} units, field 'config' gives "
                f"{config.nav_members} member(s) of {config.nav.n_units}"
            )
        mem = None
        if (config.memory is None) != ("memory" not in modules):
            raise FileFormatError(
                f"{path}: field 'config.memory' does not match the saved modules (module "
                f"'memory' {'missing' if 'memory' not in modules else 'unexpected'})"
            )
        if config.memory is not None:
            mem, mem_ro = modules["memory"]
            if mem.n_inputs != nav.n_inputs or mem_ro.n_outputs != nav_ro.n_outputs:
                raise FileFormatError(f"{path}: module 'memory' does not fit 'navigation'")
            nav_ro = Readout(
                np.concatenate([nav_ro.W_out, mem_ro.W_out], axis=1), nav_ro.bias, nav_ro.ridge
            )
        info = meta.get("info", {})
        speed = info.get("max_speed", DEFAULT_MAX_SPEED) if isinstance(info, dict) else None
        if not (is_number(speed) and np.isfinite(speed) and speed > 0):
            raise FileFormatError(
                f"{path}: field 'info.max_speed' must be a number > 0 (the wheel speed the "
                f"navigation outputs are scaled by), got {speed!r}"
            )
        return cls(world, config, loc, nav, loc_ro, nav_ro, dict(info), mem=mem)


def _navigation_reservoirs(
    world: World, config: HierarchyConfig
) -> tuple[Reservoir, Reservoir | None]:
    """The navigation and memory reservoirs of `config` (its seed, `nav_draw`, `nav_members`)."""
    draws = [
        _draw_reservoirs(world, config, config.nav_draw + k) for k in range(config.nav_members)
    ]
    mem = None if config.memory is None else stacked_reservoirs([d[1] for d in draws])
    return stacked_reservoirs([d[0] for d in draws]), mem


def stacked_reservoirs(blocks: Sequence[Reservoir]) -> Reservoir:
    """Reservoirs of the same inputs side by side as one: W block-diagonal, W_in and b stacked."""
    if len(blocks) == 1:
        return blocks[0]
    n = sum(r.n_units for r in blocks)
    W = np.zeros((n, n))
    i = 0
    for r in blocks:
        W[i : i + r.n_units, i : i + r.n_units] = r.W
        i += r.n_units
    return Reservoir.from_weights(
        dataclasses.replace(blocks[0].config, n_units=n),
        np.concatenate([r.W_in for r in blocks]),
        W,
        np.concatenate([r.bias for r in blocks]),
    )


def _block(res: Reservoir, k: int, K: int) -> Reservoir:
    """Reservoir k of the K that `stacked_reservoirs` set side by side in `res`."""
    n = res.n_units // K
    i = slice(k * n, (k + 1) * n)
    config = dataclasses.replace(res.config, n_units=n)
    return Reservoir.from_weights(config, res.W_in[i], res.W[i, i], res.bias[i])


def _draw_reservoirs(
    world: World, config: HierarchyConfig, draw: int
) -> tuple[Reservoir, Reservoir | None]:
    """Draw `draw` of the navigation and memory reservoirs of `config`'s seed for `world`."""
    tree = SeedTree(config.seed).child("reservoir")
    seed_nav = tree.child("navigation", draw).integer()
    seed_mem = tree.child("memory", draw).integer()
    R, G = world.n_rooms, len(world.goal_rooms)
    n_rooms = 2 * R + trace_size(world, config)
    n_nav = world_sensor_count() + n_rooms + G
    scaling = (
        [config.sensor_scaling] * world_sensor_count()
        + [config.room_scaling] * n_rooms
        + [config.goal_scaling] * G
    )
    nav = Reservoir(config.nav.reservoir_config(n_nav, seed_nav, scaling))
    mem = None
    if config.memory is not None:
        mem = Reservoir(config.memory.reservoir_config(n_nav, seed_mem, scaling))
    return nav, mem


def trace_size(world: World, config: HierarchyConfig) -> int:
    """Navigation inputs of the previous-room trace: the number of rooms, or 0 without it."""
    return world.n_rooms if config.room_trace_leak > 0 else 0


def trace_step(trace: np.ndarray, prev_code: np.ndarray, leak: float) -> np.ndarray:
    """One navigation update of the previous-room trace, (1 - a) r + a p: (B, R) -> (B, R)."""
    return (1.0 - leak) * trace + leak * prev_code


def world_sensor_count() -> int:
    """Number of IR sensors the modules read (the robot's 8)."""

    return SensorParams().n_sensors
