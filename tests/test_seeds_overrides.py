"""`benchmarks/seeds.py`'s FIELD=VALUE overrides of the experiment's configuration."""

from __future__ import annotations

import sys
from pathlib import Path

import pytest

from rcnav.experiment.config import ExperimentConfig
from rcnav.rchc.config import HierarchyConfig
from rcnav.teacher.supervisor import SupervisorConfig

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))
import seeds  # noqa: E402


def test_dotted_overrides_set_nested_fields_as_the_cli_parses_them():
    cfg, out = seeds.configured(["memory_units=1600", "hierarchy.loc.spectral_radius=0.9"])
    assert cfg.hierarchy.memory.n_units == 1600 and cfg.hierarchy.loc.spectral_radius == 0.9
    assert cfg.hierarchy.memory.connectivity == 0.025  # connections a unit kept
    assert cfg.hierarchy.nav == HierarchyConfig().nav  # the rest left as it was
    assert out == {"memory_units": 1600, "hierarchy.loc.spectral_radius": 0.9}


def test_a_path_through_an_unset_dataclass_field_starts_from_its_defaults():
    assert ExperimentConfig().loc_supervisor is None
    cfg, _ = seeds.configured(["loc_supervisor.goal_set=all"])
    assert cfg.loc_supervisor == SupervisorConfig(goal_set="all")
    # a field with a default factory starts from the factory's value, not the type's defaults
    cfg, _ = seeds.configured(["hierarchy.memory=null", "hierarchy.memory.leak_rate=0.2"])
    assert cfg.hierarchy.memory.leak_rate == 0.2
    assert cfg.hierarchy.memory.n_units == HierarchyConfig().memory.n_units


@pytest.mark.parametrize(
    "arg, message",
    [
        ("nonsense=1", "nonsense: unknown field"),
        ("memory_units.n=3", "memory_units: unknown field"),
        ("seed=3", "set by the script"),
        ("novalue", "expected PATH=VALUE"),
        ("hierarchy.memory.ridge=1", "memory.ridge: not used"),
    ],
)
def test_bad_overrides_are_refused_before_any_work(arg, message):
    with pytest.raises(SystemExit, match=message):
        seeds.configured([arg])
