"""Recorded supervisor drives: batched recording, `.npz` + JSON storage, and validated loading."""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from rcnav.env.robot import RobotParams, SensorParams
from rcnav.env.simulator import SimState, Simulator
from rcnav.env.task import NavigationTask
from rcnav.env.world import World, check_world_stamp
from rcnav.errors import ConfigError, FileFormatError
from rcnav.fileio import load_bundle, save_bundle
from rcnav.parallel import single_blas_thread
from rcnav.progress import progress_bar
from rcnav.seeds import SeedTree
from rcnav.teacher.supervisor import Supervisor, SupervisorConfig, task_rules

DATASET_KIND = "rcnav-dataset"
#: 2: the sidecar's body hash is required; version 1 files (some without it) are still read.
DATASET_VERSION = 2
DATASET_LEGACY_VERSIONS = (1,)
#: The paper's dataset sizes in control steps (Section III): E1 and, to the same order, E2.
PAPER_SIZES = {"loc_train": 500_000, "nav_train": 100_000, "loc_test": 50_000}

# name -> (dtype, trailing shape given n_sensors); every array is (B, T, ...).
_FIELDS: dict[str, tuple[str, tuple[str, ...]]] = {
    "sensors": ("float64", ("n_sensors",)),
    "goal": ("int64", ()),
    "room": ("int64", ()),
    "prev_room": ("int64", ()),
    "command": ("float64", ("2",)),
    "executed": ("float64", ("2",)),
    "perturbed": ("bool", ()),
    "pose": ("float64", ("3",)),
    "segment": ("int64", ()),
}


@dataclass(eq=False)
class Dataset:
    """B sequences of T control steps, batch-first.

    sensors (B, T, 8) readings in [0, 1]; goal, room, prev_room (B, T) room ids (prev_room 0 = not
    yet defined, before the first room change); command (B, T, 2) the supervisor's wheel speeds,
    executed (B, T, 2) what was applied (differs where perturbed (B, T) is true); pose (B, T, 3);
    segment (B, T) route segment counter (a new goal starts a new segment). Each sequence is one
    robot's continuous drive (an episode).
    """

    sensors: np.ndarray
    goal: np.ndarray
    room: np.ndarray
    prev_room: np.ndarray
    command: np.ndarray
    executed: np.ndarray
    perturbed: np.ndarray
    pose: np.ndarray
    segment: np.ndarray
    meta: dict[str, Any] = field(default_factory=dict)

    @property
    def n_sequences(self) -> int:
        """B."""
        return self.sensors.shape[0]

    @property
    def n_steps(self) -> int:
        """T."""
        return self.sensors.shape[1]

    @property
    def n_samples(self) -> int:
        """B * T."""
        return self.n_sequences * self.n_steps

    def arrays(self) -> dict[str, np.ndarray]:
        """The arrays by name."""
        return {k: getattr(self, k) for k in _FIELDS}

    def validate(self, source: str = "dataset") -> None:
        """Check dtypes and shapes; raises FileFormatError naming `source` and the field."""
        if self.sensors.ndim != 3:
            raise FileFormatError(
                f"{source}: sensors: expected (B, T, n_sensors), got {self.sensors.shape}"
            )
        B, T, n_s = self.sensors.shape
        if B == 0 or T == 0:
            raise FileFormatError(f"{source}: sensors: empty dataset (shape {self.sensors.shape})")
        for key in ("sensors", "robot"):
            if not isinstance(self.meta.get(key, {}), dict):
                raise FileFormatError(f"{source}: metadata field '{key}' must be a JSON object")
        want_s = self.meta.get("sensors", {}).get("angles_deg")
        if want_s is not None and not isinstance(want_s, list | tuple):
            raise FileFormatError(
                f"{source}: metadata field 'sensors.angles_deg' must be a list, got "
                f"{_short(want_s)}"
            )
        for key in ("max_speed", "dt"):
            v = self.meta.get("robot", {}).get(key, 1.0)
            if not (is_number(v) and np.isfinite(v) and v > 0):
                raise FileFormatError(
                    f"{source}: metadata field 'robot.{key}' must be a number > 0, got {_short(v)}"
                )
        if want_s is not None and len(want_s) != n_s:
            raise FileFormatError(
                f"{source}: sensors: {n_s} readings per step, but 'sensors.angles_deg' in the "
                f"metadata lists {len(want_s)} sensors"
            )
        for name, (dtype, trail) in _FIELDS.items():
            a = getattr(self, name)
            want = (B, T) + tuple(n_s if t == "n_sensors" else int(t) for t in trail)
            if a.shape != want:
                raise FileFormatError(f"{source}: {name}: expected shape {want}, got {a.shape}")
            if a.dtype != np.dtype(dtype):
                raise FileFormatError(f"{source}: {name}: expected dtype {dtype}, got {a.dtype}")
        if (
            not np.all(np.isfinite(self.sensors))
            or self.sensors.min() < 0
            or self.sensors.max() > 1
        ):
            raise FileFormatError(f"{source}: sensors: readings must be finite and in [0, 1]")
        for name in ("command", "executed", "pose"):
            if not np.all(np.isfinite(getattr(self, name))):
                raise FileFormatError(f"{source}: {name}: values must be finite")

    def check_world(self, world: World, source: str = "dataset") -> None:
        """Check that the data were recorded in `world` (its hash), that the poses lie in it and
        that they name its rooms: room, prev_room (0: none yet) and goal (a goal room)."""
        check_world_stamp(self.meta.get("world", {}), world, source, "recorded")
        w, h = world.size
        x, y = self.pose[..., 0], self.pose[..., 1]
        out = np.flatnonzero(((x < 0) | (x > w) | (y < 0) | (y > h)).ravel())
        if out.size:
            b, t = np.unravel_index(out[0], x.shape)
            raise FileFormatError(
                f"{source}: pose: ({x[b, t]:.6g}, {y[b, t]:.6g}) (sequence {b}, step {t}) is "
                f"outside world {world.name!r} ({w:g} x {h:g} cm)"
            )
        ids = np.asarray(world.room_ids)
        checks = (
            ("room", self.room, ids),
            ("prev_room", self.prev_room, np.append(ids, 0)),
            ("goal", self.goal, np.asarray(world.goal_rooms)),
        )
        for name, values, allowed in checks:
            bad = np.setdiff1d(np.unique(values), allowed)
            if bad.size:
                raise FileFormatError(
                    f"{source}: {name}: {bad[:5].tolist()} not among the allowed ids "
                    f"{allowed.tolist()} of world {world.name!r}"
                )


def _short(value: Any) -> str:
    """repr of a value from a file, at most 60 characters."""
    text = repr(value)
    return text if len(text) <= 60 else text[:57] + "..."


def is_number(v: Any) -> bool:
    """A plain int or float (not a bool)."""
    return isinstance(v, int | float) and not isinstance(v, bool)


def record(
    world: World,
    n_samples: int,
    n_robots: int = 32,
    seed: int = 0,
    perturb: bool = True,
    supervisor: SupervisorConfig | None = None,
    robot: RobotParams | None = None,
    sensors: SensorParams | None = None,
    progress: bool = False,
    desc: str = "recording",
    driver: Callable[[np.ndarray, np.ndarray, SimState], np.ndarray] | None = None,
    mask_driver: bool = False,
    bar_position: int | None = None,
) -> Dataset:
    """Drive `n_robots` robots under the supervisor until at least `n_samples` steps are recorded.

    Each robot starts at a random pose in a random goal room; the T = ceil(n_samples / n_robots)
    steps of every robot form one sequence. With `driver(readings (B, 8), goal (B,), sim_state)
    -> commands (B, 2)`, the driver's commands are executed instead of the supervisor's (which are
    still recorded as `command`, the labels): data aggregation (DAgger) rounds. A driver row of
    NaN hands that robot back to the supervisor for the step; with `mask_driver` the steps the
    driver executed are marked `perturbed`, so that only the supervisor's recoveries from where
    the driver left the robot become targets. `bar_position`: the progress bar's line.
    """
    if not (isinstance(n_samples, int | np.integer) and n_samples >= 1):
        raise ConfigError(f"samples: must be a positive integer, got {n_samples!r}")
    if not (isinstance(n_robots, int | np.integer) and n_robots >= 1):
        raise ConfigError(f"robots: must be a positive integer, got {n_robots!r}")
    n_robots = int(min(n_robots, n_samples))
    T = -(-int(n_samples) // n_robots)
    tree = SeedTree(seed)
    sim = Simulator(world, n_robots, robot, sensors, seed=tree.child("simulator").sequence())
    sup = Supervisor(sim.params, supervisor, seed=tree.child("supervisor").sequence())
    readings = sim.reset()
    task = NavigationTask(sim, task_rules(sup.config), tree.child("task").generator())
    task.reset()
    sup.reset(sim.state, task.goal)
    B, n_s = n_robots, sim.params.sensors.n_sensors
    lim = sim.params.robot.max_speed
    out = {
        name: np.empty((T, B) + tuple(n_s if t == "n_sensors" else int(t) for t in trail), dtype)
        for name, (dtype, trail) in _FIELDS.items()
    }
    with single_blas_thread(active=driver is not None):
        for t in progress_bar(
            range(T),
            desc=desc,
            disable=not progress,
            unit="step",
            mininterval=0.5,
            position=bar_position,
        ):
            cmd, executed, perturbed = sup.act(sim.state, readings, perturb=perturb)
            if driver is not None:
                d = np.asarray(driver(readings, task.goal, sim.state), dtype=np.float64)
                drives = ~np.isnan(d).any(axis=1)
                executed = np.where(drives[:, None], np.clip(d, -lim, lim), executed)
                if mask_driver:
                    perturbed = perturbed | drives
            out["sensors"][t] = readings
            out["goal"][t] = task.goal
            out["room"][t] = sim.state.room
            out["prev_room"][t] = sim.state.prev_room
            out["pose"][t] = sim.state.pose
            out["segment"][t] = task.segment
            out["command"][t] = cmd
            out["executed"][t] = executed
            out["perturbed"][t] = perturbed
            readings = sim.step(executed)
            new = task.update().new_goal
            if new.any():
                sup.set_goal(np.flatnonzero(new), task.goal[new])
    arrays = {k: np.ascontiguousarray(np.swapaxes(v, 0, 1)) for k, v in out.items()}
    meta = {
        "world": {"name": world.name, "source": world.source, "sha256": world.sha256},
        "seed": int(seed),
        "n_robots": B,
        "n_steps": T,
        "requested_samples": int(n_samples),
        "perturb": bool(perturb),
        "mask_driver": bool(mask_driver),
        "driver": "supervisor" if driver is None else getattr(driver, "name", "external"),
        "collisions": int(sim.state.collisions.sum()),
        "collisions_per_robot": sim.state.collisions.tolist(),
        "supervisor": dataclasses.asdict(sup.config),
        "robot": dataclasses.asdict(sim.params.robot),
        "sensors": dataclasses.asdict(sim.params.sensors),
    }
    return Dataset(**arrays, meta=meta)


def save_dataset(path: str | Path, data: Dataset) -> Path:
    """Write a dataset atomically as `path` (.npz) + JSON sidecar."""
    data.validate(str(path))
    return save_bundle(path, DATASET_KIND, DATASET_VERSION, data.arrays(), data.meta)


def load_dataset(path: str | Path, world: World | None = None) -> Dataset:
    """Load and check a dataset (version, shapes, dtypes, values; `Dataset.check_world` if `world`
    is given)."""
    arrays, meta = load_bundle(
        path, DATASET_KIND, DATASET_VERSION, required=tuple(_FIELDS), legacy=DATASET_LEGACY_VERSIONS
    )
    data = Dataset(**{k: arrays[k] for k in _FIELDS}, meta=meta)
    data.validate(str(path))
    if world is not None:
        data.check_world(world, str(path))
    return data
