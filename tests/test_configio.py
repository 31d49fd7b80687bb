"""The configuration as text: TOML round trips, dotted `--set` edits, resolution per world."""

from __future__ import annotations

import dataclasses
import tomllib

import pytest

from rcnav.cli import main
from rcnav.configio import field_docs, from_mapping, set_path, to_toml
from rcnav.errors import ConfigError
from rcnav.experiment.config import ExperimentConfig
from rcnav.rchc.config import HierarchyConfig, ModuleConfig
from rcnav.teacher.supervisor import SupervisorConfig


def _changed() -> ExperimentConfig:
    """A configuration that differs from the defaults in every kind of field."""
    cfg = ExperimentConfig()
    for path, value in (
        ("hierarchy.memory", "none"),
        ("loc_supervisor.speed", "200"),
        ("recovery_steps", "[10, 20, 30, 40]"),
        ("nav_samples", "120_000"),
        ("perturb", "false"),
        ("warmup", "controller"),
        ("hierarchy.loc.ridge", "1e-6"),
    ):
        cfg = set_path(cfg, path, value)
    return cfg


@pytest.mark.parametrize("resolve", [False, True])
def test_toml_round_trip_file_config_file(tmp_path, e2, resolve):
    cfg = _changed().resolve(e2) if resolve else _changed()
    text = to_toml(cfg)
    back = from_mapping(ExperimentConfig(), tomllib.loads(text), "f.toml")
    assert back == cfg
    assert to_toml(back) == text
    # the absent memory reservoir and the unresolved choices have a name of their own
    assert 'memory = "none"' in text
    assert ('nav_members = "auto"' in text) is not resolve


def test_set_path_parses_by_the_fields_type_and_names_bad_fields():
    cfg = set_path(ExperimentConfig(), "hierarchy.loc.n_units", "400")
    assert cfg.hierarchy.loc.n_units == 400 and isinstance(cfg.hierarchy.loc.n_units, int)
    assert set_path(cfg, "oracle", "false").oracle is False
    assert set_path(cfg, "loc_supervisor.goal_set", "all").loc_supervisor == SupervisorConfig(
        goal_set="all"
    )
    for path, value, message in (
        ("hierarchy.loc.n_unit", "3", "hierarchy.loc.n_unit: unknown field"),
        ("hierarchy.loc.n_units", "4x", "hierarchy.loc.n_units: expected an integer"),
        ("oracle", "maybe", "oracle: expected true or false"),
        ("recovery_steps", "1,2", "recovery_steps: expected 4 values"),
        ("hierarchy.loc.leak_rate", "2", "leak_rate"),
    ):
        with pytest.raises(ConfigError, match=message):
            set_path(ExperimentConfig(), path, value)


def test_resolve_makes_the_world_choices_explicit_and_is_idempotent(e1, e2):
    e2_cfg = ExperimentConfig().resolve(e2)
    assert e2_cfg.is_resolved and e2_cfg.resolve(e2) is e2_cfg
    assert (e2_cfg.nav_members, e2_cfg.recovery_rounds, e2_cfg.nav_runs) == (2, 2, 23)
    # the navigation ridge is per 100,000 samples until resolved, then the total
    base = ExperimentConfig().hierarchy.nav.ridge
    assert e2_cfg.hierarchy.nav.ridge == pytest.approx(base * e2_cfg.nav_samples / 100_000)
    assert not e2_cfg.scale_nav_ridge
    e1_cfg = ExperimentConfig().resolve(e1)
    assert (e1_cfg.nav_members, e1_cfg.recovery_rounds, e1_cfg.nav_runs) == (1, 1, 63)
    # another seed of a resolved configuration re-resolves the seed alone
    again = dataclasses.replace(e2_cfg, seed=5).resolve(e2)
    assert again.hierarchy.seed == 5 and again.hierarchy.nav.ridge == e2_cfg.hierarchy.nav.ridge


@pytest.mark.parametrize("cls", [ExperimentConfig, HierarchyConfig, ModuleConfig])
def test_every_field_has_a_one_line_doc(cls):
    docs = field_docs(cls)
    assert set(docs) == {f.name for f in dataclasses.fields(cls)}
    assert all(docs.values())


def test_config_show_prints_the_resolved_toml(capsys, e2):
    assert main(["config", "show", "--world", "e2", "--set", "hierarchy.loc.n_units=400"]) == 0
    text = capsys.readouterr().out
    shown = from_mapping(ExperimentConfig(), tomllib.loads(text), "shown")
    want = set_path(ExperimentConfig(), "hierarchy.loc.n_units", "400").resolve(e2)
    assert shown == want


def test_a_config_file_and_sets_apply_in_order(tmp_path, capsys):
    f = tmp_path / "c.toml"
    f.write_text("kidnap_runs = 3\n[hierarchy.nav]\nn_units = 100\n")
    assert main(["config", "show", "--config", str(f), "--set", "kidnap_runs=4", "--bare"]) == 0
    shown = tomllib.loads(capsys.readouterr().out)
    assert shown["kidnap_runs"] == 4 and shown["hierarchy"]["nav"]["n_units"] == 100


@pytest.mark.parametrize(
    "args, message",
    [
        (["--set", "hierarchy.nav.n_unit=3"], "hierarchy.nav.n_unit: unknown field"),
        (["--set", "kidnap_runs=-1"], "kidnap_runs"),
        (["--set", "nonsense"], "expected PATH=VALUE"),
        (["--config", "MISSING.toml"], "MISSING.toml: cannot read"),
    ],
)
def test_bad_configuration_exits_2_before_any_work(tmp_path, capsys, args, message):
    out = tmp_path / "out"
    assert main(["reproduce", "--world", "e1", "--out", str(out), *args]) == 2
    err = capsys.readouterr().err.strip()
    assert message in err and len(err.splitlines()) == 1
    assert not out.exists()


def test_a_bad_config_file_names_the_file_and_field(tmp_path, capsys):
    f = tmp_path / "c.toml"
    f.write_text("[hierarchy]\nroom_scalin = 1.0\n")
    assert main(["config", "show", "--config", str(f)]) == 2
    assert f"{f}.hierarchy.room_scalin: unknown field" in capsys.readouterr().err


RANGED = [ExperimentConfig, HierarchyConfig, ModuleConfig, SupervisorConfig]


def _outside(bounds) -> list[float]:
    lo, hi, closed = (*bounds, True) if len(bounds) == 2 else bounds
    below = lo - 1 if closed else lo
    return [below, hi * 2 + 1, float("nan"), float("inf")]


@pytest.mark.parametrize("cls", RANGED, ids=lambda c: c.__name__)
def test_every_numeric_field_has_a_range_and_refuses_values_outside_it(cls):
    hints = {f.name: f.type for f in dataclasses.fields(cls)}
    numeric = {n for n, t in hints.items() if str(t).split(" |")[0] in ("int", "float")}
    assert numeric <= set(cls.RANGES), numeric - set(cls.RANGES)
    for name, bounds in cls.RANGES.items():
        for bad in _outside(bounds):
            value = int(bad) if "int" in str(hints[name]) and abs(bad) < 1e300 else bad
            with pytest.raises(ConfigError, match=rf"{cls.__name__}\.{name}: must be"):
                cls(**{name: value})


@pytest.mark.parametrize(
    "flag, value",
    [
        ("--nav-runs", str(10**30)),
        ("--kidnap-runs", "1000001"),
        ("--loc-units", "1000000"),
        ("--memory-units", str(10**12)),
        ("--loc-samples", str(10**12)),
        ("--nav-robots", "5000"),
        ("--nav-members", str(10**30)),
        ("--recovery-rounds", str(10**30)),
        ("--set", "supervisor.speed=nan"),
        ("--set", "hierarchy.room_scaling=1e308"),
    ],
)
def test_out_of_range_flags_exit_2_before_any_work(tmp_path, capsys, flag, value):
    out = tmp_path / "out"
    try:  # refused by the argument parser (SystemExit) or by the configuration
        code = main(["reproduce", "--world", "e1", "--out", str(out), flag, value])
    except SystemExit as e:
        code = e.code
    assert code == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "Traceback" not in err
    assert not out.exists()


def test_a_run_that_cannot_fit_in_memory_is_refused_naming_its_fields(
    tmp_path, capsys, monkeypatch
):
    from rcnav.experiment import config

    monkeypatch.setattr(config, "physical_memory", lambda: 2**30)  # a machine of 1 GiB
    out = tmp_path / "out"
    assert main(["reproduce", "--world", "e2", "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip()
    assert "nav_samples x the navigation's units" in err and "GiB" in err
    assert len(err.splitlines()) == 1 and not out.exists()


def test_a_recording_must_give_each_robot_enough_steps(e1):
    with pytest.raises(ConfigError, match="nav_samples / nav_robots"):
        ExperimentConfig(nav_samples=10_000, nav_robots=1000).resolve(e1)


@pytest.mark.parametrize("world, inputs", [("e1", 19), ("e2", 30)])
def test_the_paper_preset_is_table_i_in_every_world(world, inputs, capsys, request):
    from rcnav.rchc.model import RCHC

    w = request.getfixturevalue(world)
    assert main(["config", "show", "--preset", "paper", "--world", world]) == 0
    cfg = from_mapping(ExperimentConfig(), tomllib.loads(capsys.readouterr().out), "shown")
    h = cfg.hierarchy
    assert (h.loc.n_units, h.nav.n_units, h.memory, h.room_trace_leak) == (400, 400, None, 0.0)
    assert (h.loc.leak_rate, h.nav.leak_rate, h.loc.d_t, h.nav.d_t) == (0.01, 1.0, 10, 5)
    assert (h.loc.input_density, h.nav.input_density) == (0.3, 0.5)
    assert h.loc.spectral_radius == h.nav.spectral_radius == 0.98
    assert (cfg.loc_samples, cfg.nav_samples, cfg.test_samples) == (500_000, 100_000, 50_000)
    assert (cfg.nav_members, cfg.recovery_rounds, cfg.start_samples, cfg.perturb) == (
        1,
        0,
        0,
        False,
    )
    model = RCHC.create(w, h)
    assert model.nav.n_inputs == inputs and sum(model.room_groups) == 2 * w.n_rooms


def test_presets_are_data_resolved_like_any_config_with_sets_on_top(capsys):
    assert ExperimentConfig.preset("rcnav") == ExperimentConfig()
    assert main(["config", "show", "--preset", "paper", "--set", "nav_members=2", "--bare"]) == 0
    shown = tomllib.loads(capsys.readouterr().out)
    assert shown["nav_members"] == 2 and shown["hierarchy"]["memory"] == "none"
    with pytest.raises(ConfigError, match="unknown preset 'papr'"):
        ExperimentConfig.preset("papr")
