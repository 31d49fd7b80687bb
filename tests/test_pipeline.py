"""End to end: `rcnav reproduce / evaluate / drive`, reports, reproducibility, user worlds."""

from __future__ import annotations

import dataclasses
import json
import re
import shutil

import numpy as np
import pytest

from rcnav.cli import main
from rcnav.errors import ConfigError
from rcnav.experiment.config import ONE_MEMBER_ROUTES, ExperimentConfig
from rcnav.experiment.paper import PAPER_RESULTS
from rcnav.experiment.report import markdown_report
from rcnav.rchc.config import HierarchyConfig, ModuleConfig
from rcnav.rchc.model import RCHC

PNG = b"\x89PNG\r\n\x1a\n"
QUICK = ExperimentConfig.quick()


def _small_hierarchy() -> HierarchyConfig:
    h = HierarchyConfig()
    return dataclasses.replace(
        h,
        loc=dataclasses.replace(h.loc, n_units=200),
        nav=dataclasses.replace(h.nav, n_units=100),
        memory=dataclasses.replace(h.memory, n_units=100),
    )


# for the tests of the pipeline's mechanics (seeds, workers, selection), not of what it learns:
# small data and small reservoirs
TINY = ExperimentConfig.quick(
    loc_samples=16_000,
    nav_samples=8_000,
    test_samples=4_000,
    start_samples=2_000,
    nav_runs=4,
    kidnap_runs=0,
    recovery_rounds=0,
    hierarchy=_small_hierarchy(),
)


def _reproduce(out, world="e1", *extra):
    argv = ["reproduce", "--world", str(world), "--out", str(out), "--quick", "--quiet"]
    return main([*argv, *extra])


@pytest.fixture(scope="module")
def e1_run(tmp_path_factory):
    """One quick reproduction in E1: (output dir, exit code, report)."""
    out = tmp_path_factory.mktemp("e1_run")
    rc = _reproduce(out)
    report = json.loads((out / "report.json").read_text())
    return out, rc, report


def _strip_timings(obj):
    """The report without wall-clock measurements."""
    if isinstance(obj, dict):
        return {k: _strip_timings(v) for k, v in obj.items() if k not in ("timings", "wall_time_s")}
    if isinstance(obj, list):
        return [_strip_timings(v) for v in obj]
    return obj


def _is_int(v) -> bool:
    return isinstance(v, int) and not isinstance(v, bool)


def _check_report(report, world_name, seed=0):
    assert report["world"] == world_name
    assert report["seed"] == seed
    loc, nav, kid = report["localization"], report["navigation"], report["kidnapping"]
    for block in (loc, report["localization_perturbed"]):
        for key in ("current_accuracy", "previous_accuracy"):
            assert isinstance(block[key], float) and 0.0 <= block[key] <= 1.0
    for key in ("runs", "completed", "shortest_path", "collisions"):
        assert _is_int(nav[key]) and nav[key] >= 0
    assert 0 <= nav["shortest_path"] <= nav["completed"] <= nav["runs"]
    assert nav["runs"] == QUICK.nav_runs
    # the per-run details agree with the counts
    runs = nav["runs_detail"]
    assert len(runs) == nav["runs"]
    assert sum(r["completed"] for r in runs) == nav["completed"]
    assert sum(r["completed"] and r["shortest"] for r in runs) == nav["shortest_path"]
    assert sum(r["collisions"] for r in runs) == nav["collisions"]
    assert sum(nav["failure_categories"].values()) == nav["runs"]
    # every run that is not a shortest path left one at some doorway; a shortest one never did
    off = [r for r in runs if not (r["completed"] and r["shortest"]) and len(r["rooms"]) > 1]
    assert sum(nav["wrong_doorways"].values()) <= len(off)
    assert sum(nav["wrong_doorways"].values()) >= sum(r["completed"] for r in off)
    assert ("Where runs first left a shortest path" in markdown_report(report)) == bool(
        nav["wrong_doorways"]
    )
    assert set(kid) == set(report["config"]["kidnap_protocols"]) <= {"paper", "random"}
    for k in kid.values():
        _check_kidnapping(k)
    assert isinstance(report["wall_time_s"], float) and report["wall_time_s"] > 0
    assert report["config"]["nav_runs"] == QUICK.nav_runs
    assert report["config"]["loc_samples"] == QUICK.loc_samples


def _check_kidnapping(kid):
    """One protocol's kidnapping block: counts, rooms moved to and recovery times agree."""
    assert _is_int(kid["runs"]) and _is_int(kid["recovered"])
    assert 0 <= kid["recovered"] <= kid["runs"] == QUICK.kidnap_runs
    if "runs_detail" in kid:  # a kidnapping drive ran
        by_room = kid["by_room_moved_to"]
        assert sum(v["runs"] for v in by_room.values()) == kid["runs"]
        assert sum(v["recovered"] for v in by_room.values()) == kid["recovered"]
        moved = [r["kidnapped_to"] for r in kid["runs_detail"]]
        assert {k: v["runs"] for k, v in by_room.items()} == {str(m): moved.count(m) for m in moved}
        runs = kid["runs_detail"]
        back = [r["relocalized"] for r in runs if r["relocalized"] >= 0]
        assert kid["relocalized"] == len(back)
        goal = [r["steps"] - r["kidnap_step"] for r in runs if r["completed"]]
        for q, steps in ((kid["steps_to_relocalize"], back), (kid["steps_to_goal"], goal)):
            if steps:
                assert q["n"] == len(steps) and min(steps) <= q["median"] <= q["p90"] <= max(steps)
            else:
                assert q is None
        for r in runs:
            assert 0 < r["kidnap_step"] < r["steps"] or not r["completed"]
            assert r["relocalized"] < r["steps"] - r["kidnap_step"] or not r["completed"]


def _check_outputs(out, report):
    md = (out / "report.md").read_text()
    header = next(line for line in md.splitlines() if line.startswith("| measure"))
    assert [c.strip() for c in header.strip("|").split("|")] == ["measure", "rcnav", "paper"]
    assert report["figures"]
    for name in report["figures"]:
        assert name.endswith(".png")
        assert (out / name).read_bytes()[:8] == PNG
        assert f"]({name})" in md  # embedded in the report
    assert "trajectories.png" in report["figures"]
    assert report["model"] == "model.npz"
    assert (out / "model.npz").is_file() and (out / "model.json").is_file()
    leftovers = [p.name for p in out.iterdir() if p.name.startswith(".") or ".tmp" in p.name]
    assert leftovers == []


def test_reproduce_quick_e1(e1_run, e1):
    out, rc, report = e1_run
    assert rc == 0
    _check_report(report, "e1")
    _check_outputs(out, report)
    # the saved model loads into E1 and is a trained RC-HC model
    model = RCHC.load(out / "model.npz", e1)
    assert model.loc_readout.n_outputs == 8 and model.nav.n_inputs == 19 + 4


def test_reproduce_is_reproducible(e1_run, tmp_path):
    out, _, report = e1_run
    assert _reproduce(tmp_path) == 0
    again = json.loads((tmp_path / "report.json").read_text())
    assert _strip_timings(again) == _strip_timings(report)
    with np.load(out / "model.npz") as a, np.load(tmp_path / "model.npz") as b:
        assert sorted(a.files) == sorted(b.files)
        for k in a.files:
            np.testing.assert_array_equal(a[k], b[k])


def test_evaluate_prints_a_summary_line_or_json(e1_run, capsys):
    out, _, _ = e1_run
    capsys.readouterr()
    args = ["evaluate", "--model", str(out), "--world", "e1", "--quick", "--quiet"]
    assert main(args) == 0
    line = capsys.readouterr().out.strip()
    assert len(line.splitlines()) == 1 and f"/{QUICK.nav_runs} completed" in line
    assert main([*args, "--json"]) == 0
    rep = json.loads(capsys.readouterr().out)
    nav = rep["navigation"]
    assert nav["runs"] == QUICK.nav_runs
    assert 0 <= nav["shortest_path"] <= nav["completed"] <= nav["runs"]
    assert "runs_detail" not in nav
    assert {k["runs"] for k in rep["kidnapping"].values()} == {QUICK.kidnap_runs}
    assert all("runs_detail" not in k for k in rep["kidnapping"].values())


def test_reproduce_e2_quick_averages_two_navigation_members(tmp_path, capsys, e2):
    """E2 (12 routes) gets two navigation members by default: the report says so, the saved
    model holds both, and `rcnav evaluate` on it drives the report's runs again, run for run."""
    out = tmp_path / "e2"
    # (2 runs: the quick model's E2 runs mostly time out, and E2's limits are long)
    assert _reproduce(out, "e2", "--kidnap-runs", "0", "--nav-runs", "2") == 0
    report = json.loads((out / "report.json").read_text())
    # the report stores the resolved configuration: what was run
    assert report["config"]["nav_members"] == 2 and ExperimentConfig().nav_members is None
    assert report["config"]["hierarchy"]["nav_members"] == 2
    # and two recovery rounds for each member (the quick run's second set smaller)
    assert report["config"]["recovery_rounds"] == 2 and ExperimentConfig().recovery_rounds is None
    model = RCHC.load(out / "model.npz", e2)
    rounds = [
        d["samples"]
        for d in model.info["datasets"]["navigation"]
        if d["driver"] == "rc-hc+supervisor"
    ]
    q = QUICK
    assert rounds == [q.recovery_samples, q.later_recovery_samples] * 2
    assert model.config.nav_members == 2 and model.nav.n_units == 2 * HierarchyConfig().nav.n_units
    assert "navigation_members" in report["timings"]
    capsys.readouterr()
    argv = ["evaluate", "--model", str(out), "--world", "e2", "--quick", "--quiet"]
    assert main([*argv, "--kidnap-runs", "0", "--nav-runs", "2", "--json"]) == 0
    again = json.loads(capsys.readouterr().out)["navigation"]
    assert again["runs"] == 2
    for key in ("runs", "completed", "shortest_path", "collisions"):
        assert again[key] == report["navigation"][key]


def test_drive_writes_png(e1_run, tmp_path, capsys):
    out, _, _ = e1_run
    png = tmp_path / "drive.png"
    rc = main(
        [
            "drive",
            "--model",
            str(out / "model.npz"),
            "--world",
            "e1",
            "--start",
            "1",
            "--goal",
            "3",
            "--out",
            str(png),
        ]
    )
    assert rc in (0, 1)
    assert png.read_bytes()[:8] == PNG
    text = capsys.readouterr().out
    assert ("NOT reached" in text) == (rc == 1)


@pytest.mark.parametrize(
    ("start", "goal", "says"),
    [
        ("1", "9", "goal 9 is not one of"),  # no such room
        ("9", "1", "no room 9 (start)"),
        ("1", "4", "goal 4 is not one of"),  # E1's corridor: not a goal room
        ("3", "3", "the same room"),
    ],
)
def test_drive_refuses_rooms_it_cannot_drive(e1_run, tmp_path, capsys, start, goal, says):
    out, _, _ = e1_run
    rc = main(
        [
            "drive",
            "--model",
            str(out),
            "--world",
            "e1",
            "--start",
            start,
            "--goal",
            goal,
            "--out",
            str(tmp_path / "d.png"),
        ]
    )
    assert rc == 2
    assert says in capsys.readouterr().err
    assert not (tmp_path / "d.png").exists()


def test_missing_model_dir(tmp_path, capsys):
    missing = tmp_path / "no_such_model"
    rc = main(["evaluate", "--model", str(missing), "--world", "e1", "--quick", "--quiet"])
    assert rc == 2
    assert "no_such_model" in capsys.readouterr().err
    rc = main(
        [
            "drive",
            "--model",
            str(missing),
            "--world",
            "e1",
            "--start",
            "1",
            "--goal",
            "2",
            "--out",
            str(tmp_path / "d.png"),
        ]
    )
    assert rc == 2
    assert "no_such_model" in capsys.readouterr().err


def test_corrupt_model(e1_run, tmp_path, capsys):
    out, _, _ = e1_run
    bad = tmp_path / "bad"
    bad.mkdir()
    shutil.copy(out / "model.npz", bad / "model.npz")
    shutil.copy(out / "model.json", bad / "model.json")
    data = bytearray((bad / "model.npz").read_bytes())
    data[len(data) // 2] ^= 0xFF
    (bad / "model.npz").write_bytes(bytes(data))
    rc = main(["evaluate", "--model", str(bad), "--world", "e1", "--quick", "--quiet"])
    assert rc == 2
    assert "model.npz" in capsys.readouterr().err
    # missing sidecar
    shutil.copy(out / "model.npz", bad / "model.npz")
    (bad / "model.json").unlink()
    rc = main(["evaluate", "--model", str(bad), "--world", "e1", "--quick", "--quiet"])
    assert rc == 2
    assert "model.json" in capsys.readouterr().err


def test_model_in_wrong_world(e1_run, capsys):
    out, _, _ = e1_run
    rc = main(["evaluate", "--model", str(out), "--world", "e2", "--quick", "--quiet"])
    assert rc == 2
    err = capsys.readouterr().err
    assert "model.npz" in err and "world" in err


def _user_world(tmp_path, text):
    world_file = tmp_path / "two.toml"
    world_file.write_text(text)
    return world_file


def test_reproduce_user_world(tmp_path, two_room_text):
    """A user world file works (kidnapping left out here; see the next test). An earlier run's
    kidnapping figure in the folder, which this report does not show, is removed."""
    out = tmp_path / "out"
    out.mkdir()
    (out / "kidnapping.png").write_bytes(b"an earlier run's")
    assert _reproduce(out, _user_world(tmp_path, two_room_text), "--kidnap-runs", "0") == 0
    report = json.loads((out / "report.json").read_text())
    assert "kidnapping" not in report
    assert not (out / "kidnapping.png").exists()
    blank = {"runs": QUICK.kidnap_runs, "recovered": 0}
    report["kidnapping"] = {p: blank for p in report["config"]["kidnap_protocols"]}
    _check_report(report, "two")
    _check_outputs(out, report)
    assert set(report["navigation"]["per_route"]) <= {"1->2", "2->1"}
    assert "`two`" in (out / "report.md").read_text()


def test_reproduce_user_world_with_kidnapping(tmp_path, two_room_text):
    out = tmp_path / "out"
    assert _reproduce(out, _user_world(tmp_path, two_room_text)) == 0
    report = json.loads((out / "report.json").read_text())
    _check_report(report, "two")
    _check_outputs(out, report)


def test_seed_table_lists_every_seed_and_starts_with_the_reported_one(tmp_path, two_room_text):
    from rcnav.env.world import parse_world
    from rcnav.experiment.reproduce import reproduce

    world = parse_world(two_room_text, "two.toml")
    rep = reproduce(world, tmp_path / "out", TINY, n_seeds=2, figures=False)
    vals = rep["seeds"]["values"]
    assert rep["seeds"]["seeds"] == [0, 1]
    assert all(len(v) == 2 for v in vals.values())
    nav = rep["navigation"]
    assert vals["navigation.runs"][0] == nav["runs"]
    assert vals["navigation.collisions"][0] == nav["collisions"]
    assert vals["navigation.shortest_path_rate"][0] == nav["shortest_path"] / nav["runs"]
    assert "navigation.collisions" in (tmp_path / "out" / "report.md").read_text()


def test_output_folder_is_checked_and_an_earlier_report_removed_first(tmp_path, capsys):
    """Before any work: --out must be a folder one can write in, and an earlier run's report and
    model are removed, so that a run that then fails leaves nothing that looks finished."""
    from rcnav.experiment.reproduce import start_output_dir

    out = tmp_path / "out"
    out.mkdir()
    for name in ("report.json", "report.md", "model.npz"):
        (out / name).write_text("earlier run")
    start_output_dir(out)
    assert sorted(p.name for p in out.iterdir()) == []
    (tmp_path / "afile").write_text("")
    assert _reproduce(tmp_path / "afile") == 2
    assert "afile: exists and is not a directory" in capsys.readouterr().err
    assert _reproduce(tmp_path / "afile" / "sub") == 2
    assert "afile" in capsys.readouterr().err


def test_reproduce_bad_world(tmp_path, capsys):
    rc = _reproduce(tmp_path / "out", tmp_path / "missing.toml")
    assert rc == 2
    assert "missing.toml" in capsys.readouterr().err


# ---------------------------------------------------------------- markdown report


def _table(md: str) -> dict[str, tuple[str, str]]:
    rows = {}
    for line in md.splitlines():
        if line.startswith("| ") and not line.startswith("| measure"):
            cells = [c.strip() for c in line.strip().strip("|").split("|")]
            if len(cells) == 3:
                rows[cells[0]] = (cells[1], cells[2])
    return rows


def _fake_report(world: str) -> dict:
    from rcnav.env.world import BUILTIN_WORLDS, load_world

    return {
        "world": world,
        "world_sha256": load_world(world).sha256 if world in BUILTIN_WORLDS else None,
        "seed": 4,
        "wall_time_s": 12.5,
        "localization": {"current_accuracy": 0.8125, "previous_accuracy": 0.5},
        "navigation": {
            "runs": 10,
            "completed": 7,
            "shortest_path": 5,
            "collisions": 3,
            "failure_categories": {"ok": 5, "detour": 2, "timeout": 3},
            "closed_loop_localization": {"current_accuracy": 0.25, "previous_accuracy": 0.75},
        },
        "kidnapping": {"random": {"runs": 4, "recovered": 1, "collisions": 0}},
    }


def test_markdown_report_puts_paper_beside_ours():
    rows = _table(markdown_report(_fake_report("e1")))
    assert rows["Localization, current room (test set)"] == ("81.25 %", "97.50 %")
    assert rows["Localization, previous room (test set)"] == ("50.00 %", "97.80 %")
    assert rows["Navigation, shortest path"] == ("5 / 10", "63 / 63")
    assert rows["Navigation, task completion"] == ("7 / 10", "63 / 63")
    assert rows["Navigation, collisions (contact events)"] == ("3", "0")
    assert rows["Kidnapping (random protocol), recovered"][0] == "1 / 4"
    p = PAPER_RESULTS["e1"]
    assert (p["current_accuracy"], p["shortest_path"], p["runs"]) == (0.975, 63, 63)
    perturbed = "Localization on a test drive with perturbation bursts, current / previous"
    assert perturbed not in rows
    rep = _fake_report("e1")
    rep["localization_perturbed"] = {"current_accuracy": 0.75, "previous_accuracy": 0.5}
    assert _table(markdown_report(rep))[perturbed] == ("75.00 % / 50.00 %", "-")
    by_room = "Kidnapping (random protocol), recovered by the room moved to"
    assert by_room not in rows
    rep["kidnapping"]["random"]["by_room_moved_to"] = {
        "2": {"runs": 3, "recovered": 1},
        "4": {"runs": 1, "recovered": 0},
    }
    assert _table(markdown_report(rep))[by_room] == ("2: 1 / 3, 4: 0 / 1", "-")


def test_markdown_report_lists_closed_loop_localization_by_room():
    rep = _fake_report("e2")
    name = "Closed-loop localization by true current room"
    assert name not in _table(markdown_report(rep))
    rep["navigation"]["closed_loop_localization"]["current_by_room"] = {
        "2": {"accuracy": 0.5, "updates": 30},
        "9": {"accuracy": 1.0, "updates": 10},
    }
    cell = "2: 50.00 % (75% of the time), 9: 100.00 % (25% of the time)"
    assert _table(markdown_report(rep))[name] == (cell, "-")


def test_markdown_report_lists_the_routes():
    rep = _fake_report("e1")
    assert "| route" not in markdown_report(rep)
    rep["navigation"]["per_route"] = {
        "1->3": {"runs": 6, "completed": 5, "shortest": 4},
        "3->1": {"runs": 4, "completed": 2, "shortest": 1},
    }
    lines = markdown_report(rep).splitlines()
    assert "| 1->3 | 6 | 5 | 4 |" in lines and "| 3->1 | 4 | 2 | 1 |" in lines
    assert lines.index("| 1->3 | 6 | 5 | 4 |") + 1 == lines.index("| 3->1 | 4 | 2 | 1 |")


def test_markdown_report_e2_and_unknown_world():
    rows = _table(markdown_report(_fake_report("e2")))
    assert rows["Localization, current room (test set)"][1] == "96.33 %"
    assert rows["Navigation, shortest path"][1] == "15 / 23"
    assert rows["Navigation, collisions (contact events)"][1] == "-"
    md = markdown_report(_fake_report("mine"))
    rows = _table(md)
    assert rows["Localization, current room (test set)"] == ("81.25 %", "-")
    assert rows["Navigation, shortest path"] == ("5 / 10", "-")
    assert "seed 4" in md


def test_runs_for(e1, e2, two_room_text):
    from rcnav.env.world import parse_world

    cfg = ExperimentConfig()
    assert cfg.resolve(e1).nav_runs == PAPER_RESULTS["e1"]["runs"] == 63
    two = parse_world(two_room_text)
    assert cfg.resolve(two).nav_runs == 10 * len(two.routes) == 20
    assert ExperimentConfig(nav_runs=5).resolve(e1).nav_runs == 5


def test_a_changed_copy_of_e1_is_not_the_papers_e1(e1):
    """The paper's figures and run counts belong to the built-in E1, not to every world that a
    user named "e1": a copy with a door moved gets the other worlds' defaults."""
    from rcnav.env.world import builtin_world_path, parse_world

    text = builtin_world_path("e1").read_text()
    same = parse_world(text, source="copy.toml")
    assert ExperimentConfig().resolve(same).nav_runs == 63
    moved = parse_world(text.replace("center = [82.5, 45.0]", "center = [80.0, 45.0]"), "copy.toml")
    assert moved.name == "e1" and moved.sha256 != e1.sha256
    assert ExperimentConfig().resolve(moved).nav_runs == 10 * len(moved.routes) == 60
    rep = {**_fake_report("e1"), "world_sha256": moved.sha256}
    assert _table(markdown_report(rep))["Navigation, shortest path"] == ("5 / 10", "-")


def test_nav_samples_follow_the_routes(e1, e2, two_room_text):
    from rcnav.env.world import parse_world
    from rcnav.teacher.recording import PAPER_SIZES

    cfg = ExperimentConfig()
    assert cfg.resolve(e1).nav_samples == PAPER_SIZES["nav_train"]  # the paper's E1 data
    assert cfg.resolve(parse_world(two_room_text)).nav_samples == PAPER_SIZES["nav_train"]
    n2 = cfg.resolve(e2).nav_samples
    length = sum(e2.path_length(e2.route(a, b)) for a, b in e2.routes)
    assert n2 % 20_000 == 0 and abs(n2 - 100 * length) <= 10_000
    assert n2 > 3 * PAPER_SIZES["nav_train"]  # E2's routes are much longer than E1's
    assert ExperimentConfig(nav_samples=5_000).resolve(e2).nav_samples == 5_000
    # the navigation ridge is per 100,000 samples
    base = cfg.hierarchy.nav.ridge
    assert cfg.resolve(e1).hierarchy.nav.ridge == base
    assert cfg.resolve(e2).hierarchy.nav.ridge == pytest.approx(base * n2 / 100_000)
    assert ExperimentConfig(nav_samples=50_000).resolve(e2).hierarchy.nav.ridge == base / 2
    off = ExperimentConfig(scale_nav_ridge=False)
    assert off.resolve(e1).hierarchy == off.hierarchy
    assert off.resolve(e2).hierarchy == dataclasses.replace(off.hierarchy, nav_members=2)
    assert cfg.resolve(e2).hierarchy.loc == cfg.hierarchy.loc


@pytest.mark.parametrize("bad", [0, -5, 2.5, "many"])
@pytest.mark.parametrize("name", ["nav_samples", "recovery_samples", "later_recovery_samples"])
def test_sample_counts_reject_nonsense(name, bad):
    with pytest.raises(ConfigError, match=name):
        ExperimentConfig(**{name: bad})


@pytest.mark.parametrize(
    "make, field",
    [
        (lambda: ExperimentConfig(seed=-1), "ExperimentConfig.seed"),
        (lambda: ExperimentConfig(seed=1.5), "ExperimentConfig.seed"),
        (lambda: ExperimentConfig(robots=True), "ExperimentConfig.robots"),
        (lambda: ExperimentConfig(nav_samples=True), "ExperimentConfig.nav_samples"),
        (lambda: HierarchyConfig(seed=-1), "HierarchyConfig.seed"),
        (lambda: ModuleConfig(n_units=0), "n_units"),
        (lambda: ModuleConfig(leak_rate=2.0), "leak_rate"),
        (lambda: ModuleConfig(connectivity=0.0), "connectivity"),
    ],
)
def test_configs_reject_nonsense_when_made(make, field):
    """At construction, naming the field, not later inside NumPy or a reservoir."""
    with pytest.raises(ConfigError, match=re.escape(field)):
        make()
    assert ExperimentConfig(seed=np.int64(3)).seed == 3


def test_closed_loop_rejects_nonsense_counts(e1_run):
    from rcnav.env.world import load_world
    from rcnav.experiment.closed_loop import closed_loop
    from rcnav.rchc.model import RCHC

    out = e1_run[0]
    model = RCHC.load(out / "model.npz", load_world("e1"))
    for kw, field in (({"n_runs": 0}, "n_runs"), ({"n_runs": 2, "n_robots": 0}, "n_robots")):
        with pytest.raises(ConfigError, match=field):
            closed_loop(model, **kw)


@pytest.mark.parametrize("bad", [-1, 2.5, True, "two"])
def test_recovery_rounds_reject_nonsense(bad):
    with pytest.raises(ConfigError, match="recovery_rounds"):
        ExperimentConfig(recovery_rounds=bad)


def test_recovery_rounds_follow_the_routes(e1, e2, two_room_text):
    from rcnav.env.world import parse_world

    cfg = ExperimentConfig()
    assert cfg.recovery_rounds is None
    for world in (e1, e2, parse_world(two_room_text)):
        many = len(world.routes) > ONE_MEMBER_ROUTES
        assert cfg.resolve(world).recovery_rounds == (2 if many else 1)
        # the same rule as the navigation members'
        assert cfg.resolve(world).recovery_rounds == cfg.resolve(world).nav_members
    assert cfg.resolve(e2).recovery_rounds == 2 and cfg.resolve(e1).recovery_rounds == 1  # README
    for n in (0, 1, 3):
        assert ExperimentConfig(recovery_rounds=n).resolve(e2).recovery_rounds == n
        assert ExperimentConfig(recovery_rounds=n).resolve(e1).recovery_rounds == n


def test_recovery_samples_follow_the_routes(e1, e2, two_room_text):
    from rcnav.env.world import parse_world
    from rcnav.experiment.config import RECOVERY_SAMPLES_PER_ROUTE

    cfg = ExperimentConfig()
    two = parse_world(two_room_text)
    for world, routes in ((e1, 6), (e2, 12), (two, 2)):
        assert len(world.routes) == routes
        assert cfg.resolve(world).recovery_samples == routes * RECOVERY_SAMPLES_PER_ROUTE
    assert cfg.resolve(e1).recovery_samples == 180_000  # the size measured for E1 (README)
    assert ExperimentConfig(recovery_samples=70_000).resolve(e2).recovery_samples == 70_000
    # every later round: as many as the first, unless set
    for world in (e1, e2):
        r = cfg.resolve(world)
        assert r.later_recovery_samples == r.recovery_samples
    assert cfg.resolve(e2).later_recovery_samples == 360_000
    set_first = ExperimentConfig(recovery_samples=70_000).resolve(e2)
    assert (set_first.recovery_samples, set_first.later_recovery_samples) == (70_000, 70_000)
    set_later = ExperimentConfig(recovery_samples=70_000, later_recovery_samples=50_000)
    r = set_later.resolve(e2)
    assert (r.recovery_samples, r.later_recovery_samples) == (70_000, 50_000)
    # the sized round is checked against the warm-up too, once the world is known
    many = ExperimentConfig(recovery_robots=64)
    assert many.resolve(e2).recovery_samples == 360_000  # 5,625 steps a robot
    with pytest.raises(ConfigError, match="recovery_samples / recovery_robots.*never drive"):
        many.resolve(two)  # 938 steps a robot
    assert ExperimentConfig(recovery_rounds=0, recovery_robots=64).resolve(two).recovery_samples


def test_training_records_the_recovery_round_sized_by_the_routes(two_room_text, monkeypatch):
    from rcnav.env.world import parse_world
    from rcnav.experiment import config as experiment_config
    from rcnav.experiment import training

    monkeypatch.setattr(experiment_config, "RECOVERY_SAMPLES_PER_ROUTE", 2_100)
    world = parse_world(two_room_text)
    cfg = ExperimentConfig.quick(recovery_samples=None, recovery_robots=1, start_samples=0)
    tr = training.train(world, cfg)
    assert [d.meta["driver"] for d in tr.nav_sets] == ["supervisor", "rc-hc+supervisor"]
    assert tr.nav_sets[1].n_samples == 2 * 2_100


def test_training_records_a_second_recovery_round_of_the_first_ones_size(
    two_room_text, monkeypatch
):
    from rcnav.env.world import parse_world
    from rcnav.experiment import config as experiment_config
    from rcnav.experiment import training

    monkeypatch.setattr(experiment_config, "RECOVERY_SAMPLES_PER_ROUTE", 2_100)
    world = parse_world(two_room_text)
    cfg = ExperimentConfig.quick(
        recovery_rounds=2,
        recovery_samples=None,
        later_recovery_samples=None,
        recovery_robots=1,
        start_samples=0,
    )
    tr = training.train(world, cfg)
    rounds = tr.nav_sets[1:]
    assert [d.meta["driver"] for d in rounds] == ["rc-hc+supervisor"] * 2
    assert [d.n_samples for d in rounds] == [2 * 2_100, 2 * 2_100]
    # each round from seeds of its own
    assert rounds[0].meta["seed"] != rounds[1].meta["seed"]
    assert not np.array_equal(rounds[0].sensors[0, :500], rounds[1].sensors[0, :500])


def test_trained_model_records_the_scaled_ridge(e1):
    from rcnav.experiment.training import train

    cfg = ExperimentConfig.quick(loc_samples=8_000, nav_samples=4_000)
    model = train(e1, cfg).model
    assert model.config.nav.ridge == pytest.approx(cfg.hierarchy.nav.ridge * 4_000 / 100_000)
    assert model.nav_readout.ridge == pytest.approx(model.config.nav.ridge)


def test_runs_for_e2_matches_paper(e2):
    assert ExperimentConfig().resolve(e2).nav_runs == PAPER_RESULTS["e2"]["runs"]


def test_recovery_round_masks_the_controller_and_keeps_the_supervisors_recoveries(e1):
    from rcnav.experiment.training import ControllerDriver, train

    cfg = ExperimentConfig.quick(
        recovery_rounds=1,
        recovery_samples=48_000,
        recovery_robots=16,
        recovery_steps=(20, 40, 30, 60),
        start_samples=0,
    )
    tr = train(e1, cfg)
    assert len(tr.nav_sets) == 2 and len(tr.loc_sets) == 1
    rec = tr.nav_sets[1]
    assert rec.n_sequences == 16
    assert rec.meta["driver"] == "rc-hc+supervisor" and rec.meta["mask_driver"]
    # the supervisor drives first (1,000-2,000 steps), then the two alternate
    assert not rec.perturbed[:, :1000].any()
    later = rec.perturbed[:, 2000:]
    assert 0.2 < later.mean() < 0.5  # controller phases of 20-40 steps, supervisor ones of 30-60
    # where the supervisor drives, what is executed is its own command
    sup = ~rec.perturbed
    np.testing.assert_array_equal(rec.executed[sup], rec.command[sup])
    # and the driver alone alternates as documented
    drv = ControllerDriver(tr.model, 2, (5, 5, 7, 7), seed=0)
    rows = [drv(np.zeros((2, 8)), e1.goal_rooms[:2], None) for _ in range(2500)]
    driving = ~np.isnan(np.array(rows)[:, :, 0])
    start = np.argmax(driving, axis=0)
    assert (start >= 1000).all() and (start <= 2001).all()
    for b in range(2):
        runs = np.diff(np.flatnonzero(np.diff(driving[start[b] :, b].astype(int)) != 0))
        assert set(runs[:-1].tolist()) <= {5, 7} and len(runs) > 10


def test_recovery_round_refit_takes_the_controllers_states(e1, monkeypatch):
    """The refit after a recovery round runs no reservoir over the round's drive: it takes the
    states the controller computed on it, and gets the readout of a refit from scratch."""
    from rcnav.experiment.training import train
    from rcnav.rchc.model import RCHC

    batches = []
    nav_states = RCHC.nav_states
    monkeypatch.setattr(
        RCHC, "nav_states", lambda self, u: batches.append(len(u)) or nav_states(self, u)
    )
    cfg = ExperimentConfig.quick(
        recovery_rounds=1, recovery_samples=9_000, recovery_robots=3, start_samples=0
    )
    tr = train(e1, cfg)
    assert [d.n_sequences for d in tr.nav_sets] == [16, 3]
    assert batches == [16]
    m = tr.model
    fresh = RCHC(e1, m.config, m.loc, m.nav, m.loc_readout, mem=m.mem)
    fresh.fit_navigation(tr.nav_sets)
    assert batches == [16, 16, 3]
    np.testing.assert_allclose(m.nav_readout.W_out, fresh.nav_readout.W_out, rtol=1e-6, atol=1e-9)


def test_recovery_round_too_short_for_the_warm_up_is_rejected():
    from rcnav.experiment.config import HANDOVER_WARMUP

    # 60,000 samples over 32 robots: 1,875 steps each, all of them the supervisor's warm-up
    with pytest.raises(ConfigError, match="recovery_samples / recovery_robots.*never drive"):
        ExperimentConfig(recovery_rounds=1, recovery_samples=60_000, recovery_robots=32)
    n = 8 * (HANDOVER_WARMUP[1] + 1)
    ExperimentConfig(recovery_rounds=1, recovery_samples=n, recovery_robots=8)
    with pytest.raises(ConfigError, match="recovery_samples / recovery_robots"):
        ExperimentConfig(recovery_rounds=1, recovery_samples=n - 8, recovery_robots=8)
    ExperimentConfig(recovery_rounds=0, recovery_robots=32)  # not checked when off
    # the later rounds' size as well, where there are later rounds
    with pytest.raises(ConfigError, match="later_recovery_samples / recovery_robots.*never drive"):
        ExperimentConfig(recovery_rounds=2, later_recovery_samples=n - 8, recovery_robots=8)
    ExperimentConfig(recovery_rounds=1, later_recovery_samples=n - 8, recovery_robots=8)
    with pytest.raises(ConfigError, match="later_recovery_samples"):
        ExperimentConfig(later_recovery_samples=n - 8, recovery_robots=8)  # E2: two rounds
    with pytest.raises(ConfigError, match="recovery_robots"):
        ExperimentConfig(recovery_robots=0)
    with pytest.raises(ConfigError, match="start_samples"):
        ExperimentConfig(start_samples=-1)


def test_fresh_start_drives_join_the_navigation_data(e1):
    from rcnav.experiment.training import train

    cfg = dataclasses.replace(TINY, start_samples=3_000)
    tr = train(e1, cfg)
    assert len(tr.nav_sets) == 2 and len(tr.loc_sets) == 1
    starts = tr.nav_sets[1]
    assert starts.n_sequences == cfg.robots
    assert starts.n_samples >= 3_000 and starts.n_steps == -(-3_000 // cfg.robots)
    assert starts.meta["driver"] == "supervisor"
    # fresh starts: every robot begins in a goal room, and no bursts perturb the drives
    assert np.isin(starts.room[:, 0], e1.goal_rooms).all()
    assert not starts.perturbed.any()
    np.testing.assert_array_equal(starts.executed, starts.command)
    # the readout is fitted on both recordings: refitting on them gives the same weights
    m = tr.model.redraw_navigation(0)
    m.fit_navigation(tr.nav_sets)
    np.testing.assert_allclose(m.nav_readout.W_out, tr.model.nav_readout.W_out)
    m.fit_navigation(tr.nav_sets[:1])
    assert not np.allclose(m.nav_readout.W_out, tr.model.nav_readout.W_out)
    assert ExperimentConfig().start_samples == 30_000
    off = train(e1, dataclasses.replace(TINY, start_samples=0))
    assert len(off.nav_sets) == 1


@pytest.mark.parametrize("steps", [(0, 5, 1, 2), (5, 4, 1, 2), (1, 2, 3), (1.5, 2, 3, 4)])
def test_recovery_steps_reject_nonsense(steps):
    with pytest.raises(ConfigError, match="recovery_steps"):
        ExperimentConfig(recovery_steps=steps)


def test_localization_supervisor_records_the_localization_and_test_drives(e1):
    """loc_supervisor drives the localization and test data; navigation keeps `supervisor`."""
    from rcnav.experiment.closed_loop import GOAL_DWELL
    from rcnav.experiment.training import train
    from rcnav.teacher.supervisor import SupervisorConfig

    # by default one supervisor drives everything; it switches goals as the evaluation does
    default = ExperimentConfig()
    assert default.loc_supervisor is None
    assert default.supervisor == SupervisorConfig()
    assert SupervisorConfig().goal_dwell_steps == GOAL_DWELL

    cfg = dataclasses.replace(TINY, loc_supervisor=SupervisorConfig(goal_dwell_steps=60))
    tr = train(e1, cfg)
    assert tr.loc_sets[0].meta["supervisor"]["goal_dwell_steps"] == 60
    assert tr.test_set.meta["supervisor"]["goal_dwell_steps"] == 60
    assert tr.test_set_perturbed.meta["supervisor"]["goal_dwell_steps"] == 60
    # the paper's test drive has no perturbation bursts; the second one has
    assert not tr.test_set.meta["perturb"] and not tr.test_set.perturbed.any()
    assert tr.test_set_perturbed.meta["perturb"] and tr.test_set_perturbed.perturbed.any()
    for data in tr.nav_sets:  # the long recording and the fresh starts
        assert data.meta["supervisor"]["goal_dwell_steps"] == GOAL_DWELL
    # loc_supervisor None: every drive from `supervisor`
    tr = train(e1, dataclasses.replace(TINY, loc_supervisor=None))
    assert tr.loc_sets[0].meta["supervisor"]["goal_dwell_steps"] == GOAL_DWELL


def test_supervisor_ablations_change_the_supervisors_they_name():
    from rcnav.experiment.ablations import ABLATIONS
    from rcnav.teacher.supervisor import SupervisorConfig

    base = ExperimentConfig()
    c = ABLATIONS["interior_goal_switch"][1](base)
    assert c.supervisor == SupervisorConfig(goal_dwell_steps=0) and c.loc_supervisor is None
    c = ABLATIONS["loc_interior_goal_switch"][1](base)
    assert c.supervisor == base.supervisor
    assert c.loc_supervisor == SupervisorConfig(goal_dwell_steps=0)
    c = ABLATIONS["shorter_turn_back"][1](base)
    assert c.supervisor == SupervisorConfig(turn_back_angle=np.pi) and c.loc_supervisor is None
    # with a localization supervisor of its own, both are changed
    two = ExperimentConfig(loc_supervisor=SupervisorConfig(avoid_gain=300.0))
    c = ABLATIONS["shorter_turn_back"][1](two)
    assert c.loc_supervisor == SupervisorConfig(avoid_gain=300.0, turn_back_angle=np.pi)
    c = ABLATIONS["loc_interior_goal_switch"][1](two)
    assert c.loc_supervisor == SupervisorConfig(avoid_gain=300.0, goal_dwell_steps=0)


def test_ablations_run_every_seed_and_compare_seed_by_seed(e1):
    """Per-seed rows match a direct train + evaluate of that seed; totals and changes add up."""
    from rcnav.experiment.ablations import ABLATIONS, run_ablations
    from rcnav.experiment.evaluation import evaluate
    from rcnav.experiment.training import train

    baseline = [{"shortest_path": 1}, {"shortest_path": 0}]
    (row,) = run_ablations(e1, TINY, ["float32_reservoirs"], n_seeds=2, baseline=baseline)
    per_seed = row["per_seed"]
    assert [r["seed"] for r in per_seed] == [0, 1]
    for key in ("runs", "completed", "shortest_path", "collisions"):
        assert row[key] == sum(r[key] for r in per_seed)
    assert row["runs"] == 2 * TINY.nav_runs
    assert row["shortest_path_change"] == sum(r["shortest_path"] for r in per_seed) - 1
    better = (per_seed[0]["shortest_path"] > 1) + (per_seed[1]["shortest_path"] > 0)
    worse = int(per_seed[0]["shortest_path"] < 1)
    assert (row["seeds_better"], row["seeds_worse"]) == (better, worse)
    assert row["shortest_path_change_mean"] == row["shortest_path_change"] / 2
    assert "completed_change" not in row  # the baseline given has no completions

    vcfg = dataclasses.replace(ABLATIONS["float32_reservoirs"][1](TINY), seed=1, oracle=False)
    h = vcfg.hierarchy
    assert (h.loc.dtype, h.nav.dtype, h.memory.dtype) == ("float32",) * 3
    tr = train(e1, dataclasses.replace(vcfg, kidnap_runs=0))
    rep, _ = evaluate(tr.model, vcfg, tr.test_set, seed=1)
    assert per_seed[1]["shortest_path"] == rep["navigation"]["shortest_path"]
    assert per_seed[1]["completed"] == rep["navigation"]["completed"]
    assert per_seed[1]["localization_current"] == rep["localization"]["current_accuracy"]


def test_unknown_ablation_is_refused_before_any_output(tmp_path, capsys):
    out = tmp_path / "out"
    assert _reproduce(out, "e1", "--ablations", "float32_reservoirs,nope") != 0
    err = capsys.readouterr().err
    assert "'nope'" in err and "float32_reservoirs" in err
    assert not out.exists()


def test_markdown_report_ablation_table():
    rep = _fake_report("e1")
    rep["ablations_baseline"] = {
        "localization_current": 0.5,
        "localization_previous": 0.25,
        "shortest_path": 9,
        "completed": 10,
        "runs": 20,
        "collisions": 1,
    }
    rep["ablations"] = [
        {
            "name": "x",
            "description": "a variant",
            "localization_current": 0.75,
            "localization_previous": 0.5,
            "shortest_path": 6,
            "completed": 8,
            "runs": 20,
            "collisions": 0,
            "shortest_path_change": -3,
            "shortest_path_change_mean": -1.5,
            "shortest_path_change_se": 0.5,
            "completed_change": -2,
            "seeds_better": 0,
            "seeds_worse": 2,
            "sign_test_p": 0.5,
        }
    ]
    md = markdown_report(rep)
    lines = {line.split("|")[1].strip(): line for line in md.splitlines() if line.startswith("| ")}
    assert "9 / 10 / 20" in lines["defaults"] and "50.00 % / 25.00 %" in lines["defaults"]
    row = [c.strip() for c in lines["x: a variant"].strip("|").split("|")]
    assert row[1:] == [
        "75.00 % / 50.00 %",
        "6 / 8 / 20",
        "-3 (-1.50 +- 0.50)",
        "-2",
        "0 / 2 (p 0.5)",
        "0",
    ]
    # a report of one seed has no standard error: the total alone; no completions: "-"
    del rep["ablations"][0]["shortest_path_change_se"], rep["ablations"][0]["completed_change"]
    row = [c.strip() for c in markdown_report(rep).split("x: a variant |")[1].split("|")]
    assert row[2:4] == ["-3", "-"]


def test_sign_test_p_matches_the_binomial_distribution():
    """Two-sided exact sign test against a sum over every split as likely or less."""
    from math import comb

    from rcnav.experiment.ablations import sign_test_p

    for n in range(0, 21):
        pmf = [comb(n, i) / 2**n for i in range(n + 1)]
        for better in range(n + 1):
            want = sum(q for q in pmf if q <= pmf[better] * (1 + 1e-12)) if n else 1.0
            assert sign_test_p(better, n - better) == pytest.approx(min(1.0, want), rel=1e-12)
    assert sign_test_p(10, 0) == pytest.approx(2 / 1024)
    assert sign_test_p(0, 0) == 1.0


def test_ablation_changes_are_paired_seed_by_seed():
    import statistics

    from rcnav.experiment.ablations import ablation_changes

    variant = [{"shortest_path": v, "completed": v + 1} for v in (60, 69, 66, 69)]
    base = [{"shortest_path": b, "completed": b + 2} for b in (62, 67, 66, 65)]
    ch = ablation_changes(variant, base)
    d = [-2, 2, 0, 4]
    assert ch["shortest_path_change"] == sum(d) and ch["completed_change"] == sum(d) - 4
    assert ch["shortest_path_change_mean"] == pytest.approx(statistics.mean(d))
    assert ch["shortest_path_change_se"] == pytest.approx(statistics.stdev(d) / 2)
    assert (ch["seeds_better"], ch["seeds_worse"]) == (2, 1)
    assert ch["sign_test_p"] == 1.0
    one = ablation_changes(variant[:1], base[:1])
    assert one["shortest_path_change_se"] is None and one["shortest_path_change_mean"] == -2
    with pytest.raises(ValueError, match="3 seeds against 4"):
        ablation_changes(variant[:3], base)


def test_reproduce_size_options_reach_the_config():
    from rcnav.cli import build_parser, experiment_config

    argv = [
        "reproduce",
        "--world",
        "e1",
        "--out",
        "x",
        "--loc-units",
        "400",
        "--loc-samples",
        "900000",
        "--nav-samples",
        "400000",
        "--nav-members",
        "2",
        "--memory-units",
        "1200",
        "--recovery-samples",
        "90000",
        "--later-recovery-samples",
        "70000",
        "--recovery-rounds",
        "3",
        "--shared-nav-data",
        "--dtype",
        "float32",
    ]
    cfg = experiment_config(build_parser().parse_args(argv))
    default = ExperimentConfig()
    assert not cfg.member_nav_data and default.member_nav_data
    assert cfg.nav_members == 2 and default.nav_members is None
    assert cfg.hierarchy.memory.n_units == 1200 and default.hierarchy.memory.n_units == 800
    assert cfg.recovery_samples == 90_000 and default.recovery_samples is None
    assert cfg.later_recovery_samples == 70_000 and default.later_recovery_samples is None
    assert cfg.recovery_rounds == 3 and default.recovery_rounds is None
    assert cfg.hierarchy.loc.n_units == 400 and default.hierarchy.loc.n_units == 1000
    assert (cfg.loc_samples, cfg.nav_samples) == (900_000, 400_000)
    assert cfg.hierarchy.loc.leak_rate == default.hierarchy.loc.leak_rate
    h, d = cfg.hierarchy, default.hierarchy
    assert [m.dtype for m in (h.loc, h.nav, h.memory)] == ["float32"] * 3
    assert [m.dtype for m in (d.loc, d.nav, d.memory)] == ["float64"] * 3
    assert h.nav == dataclasses.replace(d.nav, dtype="float32")
    base = experiment_config(build_parser().parse_args(argv[:5]))
    assert base == default


def test_reproduce_size_options_reject_nonsense(tmp_path, capsys):
    with pytest.raises(SystemExit) as e:
        main(["reproduce", "--out", str(tmp_path / "o"), "--loc-units", "0"])
    assert e.value.code == 2
    assert "--loc-units" in capsys.readouterr().err
    assert not (tmp_path / "o").exists()


def test_blas_runs_on_one_thread_inside_the_pipeline(e1):
    """Controller-driven recordings, fits and closed loops pin BLAS to one thread."""
    from threadpoolctl import threadpool_info, threadpool_limits

    from rcnav.experiment import closed_loop as evaluation
    from rcnav.experiment.drive import drive
    from rcnav.teacher import recording as datasets

    seen = []

    def probe(readings, goal, sim_state):
        seen.append({i["num_threads"] for i in threadpool_info() if i["user_api"] == "blas"})
        return np.zeros((readings.shape[0], 2))

    with threadpool_limits(limits=2, user_api="blas"):
        datasets.record(e1, 40, n_robots=2, seed=0, driver=probe)
    assert seen and all(s <= {1} for s in seen)
    # the supervisor alone is not pinned: its drives are the same on one or two threads
    drives = []
    for n in (1, 2):
        with threadpool_limits(limits=n, user_api="blas"):
            drives.append(datasets.record(e1, 8_000, n_robots=8, seed=4))
    for name in ("sensors", "command", "pose"):
        np.testing.assert_array_equal(getattr(drives[0], name), getattr(drives[1], name))
    from rcnav.rchc.fitting import NavigationFit

    for fn in (
        RCHC.fit_localization,
        NavigationFit.add,
        NavigationFit.solve,
        evaluation.closed_loop,
        drive,
        evaluation.localization_accuracy,
    ):
        assert hasattr(fn, "__wrapped__"), fn.__name__


def test_closed_loop_does_not_depend_on_the_callers_thread_count(e1):
    """The same seed gives bit-identical closed-loop poses with 1 or 2 BLAS threads outside."""
    from threadpoolctl import threadpool_limits

    from rcnav.experiment.closed_loop import closed_loop
    from rcnav.experiment.training import train

    # the full-sized reservoirs: products large enough for a threaded BLAS to split
    model = train(e1, dataclasses.replace(TINY, hierarchy=HierarchyConfig())).model
    poses = []
    for n in (1, 2):
        with threadpool_limits(limits=n, user_api="blas"):
            poses.append(closed_loop(model, 4, seed=3, n_robots=4).poses)
    assert poses[0].shape[1] > 0
    np.testing.assert_array_equal(poses[0], poses[1])


def test_evaluation_does_not_depend_on_the_worker_count(e1):
    """Recordings on 1 or 2 processes, drives on 1, 2 or 3: the same data, report and poses."""
    from rcnav.experiment.evaluation import evaluate
    from rcnav.experiment.training import train

    cfg = dataclasses.replace(TINY, oracle=True, kidnap_runs=2)
    tr = train(e1, cfg, workers=2)
    tr1 = train(e1, cfg, workers=1)
    for a, b in zip(
        [tr.loc_sets[0], *tr.nav_sets, tr.test_set, tr.test_set_perturbed],
        [tr1.loc_sets[0], *tr1.nav_sets, tr1.test_set, tr1.test_set_perturbed],
        strict=True,
    ):
        assert a.meta == b.meta
        np.testing.assert_array_equal(a.sensors, b.sensors)
        np.testing.assert_array_equal(a.command, b.command)
    np.testing.assert_array_equal(tr.model.nav_readout.W_out, tr1.model.nav_readout.W_out)
    reps, poses = [], []
    for workers in (1, 2, 3):
        rep, raw = evaluate(tr.model, cfg, tr.test_set, seed=0, workers=workers)
        want = {"eval_navigation", "eval_oracle", "eval_kidnapping_paper", "eval_kidnapping_random"}
        assert want <= set(rep["timings"])
        reps.append(_strip_timings(rep))
        poses.append(raw["navigation"].poses)
    assert reps[0]["kidnapping"]["paper"]["runs"] == 2 and "navigation_oracle_rooms" in reps[0]
    assert reps[1] == reps[0] and reps[2] == reps[0]
    np.testing.assert_array_equal(poses[1], poses[0])
    np.testing.assert_array_equal(poses[2], poses[0])


def test_navigation_members_are_the_models_trained_alone_side_by_side(e1):
    """With nav_members, train gives the mean of the models it gives with each nav_draw alone
    (each with its recovery round), bit for bit, and keeps every member's navigation data; the
    oracle refit of each member on its own data is that of the models alone, side by side."""
    from rcnav.experiment.training import train
    from rcnav.rchc.model import RCHC

    cfg = dataclasses.replace(
        TINY, oracle=False, recovery_rounds=1, nav_members=2, member_nav_data=False
    )
    tr = train(e1, cfg)
    assert tr.model.config.nav_members == 2 and "navigation_members" in tr.timings
    alone = [
        train(
            e1,
            dataclasses.replace(
                cfg, nav_members=1, hierarchy=dataclasses.replace(TINY.hierarchy, nav_draw=k)
            ),
        )
        for k in (0, 1)
    ]
    joined = RCHC.side_by_side([a.model for a in alone])
    np.testing.assert_array_equal(tr.model.nav_readout.W_out, joined.nav_readout.W_out)
    np.testing.assert_array_equal(tr.model.nav_readout.bias, joined.nav_readout.bias)
    np.testing.assert_array_equal(tr.model.mem.W, joined.mem.W)
    rec = [a.nav_sets[-1] for a in alone]
    assert [d.meta["seed"] for d in tr.nav_sets[-2:]] == [d.meta["seed"] for d in rec]
    np.testing.assert_array_equal(tr.nav_sets[-1].command, rec[1].command)
    assert len(tr.nav_sets) == len(alone[0].nav_sets) + 1
    assert [[d.meta["seed"] for d in sets] for sets in (tr.member_nav_sets or [tr.nav_sets])] == [
        [d.meta["seed"] for d in a.nav_sets] for a in alone
    ]
    oracles = [a.model.copy() for a in alone]
    for o, a in zip(oracles, alone, strict=True):
        o.fit_navigation(a.nav_sets, oracle=True)
    orc = tr.model.copy()
    orc.fit_navigation_members((tr.member_nav_sets or [tr.nav_sets]), oracle=True)
    expect = RCHC.side_by_side(oracles).nav_readout
    np.testing.assert_array_equal(orc.nav_readout.W_out, expect.W_out)
    np.testing.assert_array_equal(orc.nav_readout.bias, expect.bias)
    assert not np.array_equal(orc.nav_readout.W_out, tr.model.nav_readout.W_out)


def test_navigation_members_train_on_recordings_of_their_own(e1):
    """By default member 1 is trained on a navigation recording of its own (the fresh starts
    shared) and its recovery round: the joined readout is that of member 0 trained alone and
    member 1 fitted here on its datasets, bit for bit, also for the oracle refit."""
    from rcnav.experiment.training import member_nav_seed, train
    from rcnav.rchc.model import RCHC

    cfg = dataclasses.replace(TINY, oracle=False, recovery_rounds=1, nav_members=2)
    assert cfg.member_nav_data
    tr = train(e1, cfg)
    alone = train(e1, dataclasses.replace(cfg, nav_members=1))
    base, own = alone.nav_sets[:-1], tr.member_nav_sets[1]
    # member 1: its recording, the shared fresh starts (the same objects), its round
    assert own[0].meta["seed"] == member_nav_seed(cfg.seed, 1) != base[0].meta["seed"]
    assert not np.array_equal(own[0].sensors, base[0].sensors)
    assert len(own) == len(base) + 1
    assert all(x is y for x, y in zip(own[1:-1], tr.member_nav_sets[0][1:-1], strict=True))
    assert [d.meta["seed"] for d in tr.member_nav_sets[0]] == [
        d.meta["seed"] for d in alone.nav_sets
    ]
    assert len(tr.nav_sets) == len(alone.nav_sets) + 2 and tr.nav_sets[-2] is own[0]
    member1 = alone.model.redraw_navigation(1)
    member1.fit_navigation(own)
    joined = RCHC.side_by_side([alone.model, member1])
    # member 0 bit for bit; member 1 to rounding: its training's refit took the states its
    # controller computed on the round, this refit computes them again (1e-15 apart)
    cols = tr.model.member_columns()
    W, W_joined = tr.model.nav_readout.W_out, joined.nav_readout.W_out
    np.testing.assert_array_equal(W[:, cols[0]], W_joined[:, cols[0]])
    assert not np.array_equal(W[:, cols[0]], W[:, cols[1]])
    np.testing.assert_allclose(W[:, cols[1]], W_joined[:, cols[1]], rtol=1e-6, atol=1e-10)
    np.testing.assert_allclose(tr.model.nav_readout.bias, joined.nav_readout.bias, atol=1e-10)
    oracles = [alone.model.copy(), member1.copy()]
    for o, sets in zip(oracles, [alone.nav_sets, own], strict=True):
        o.fit_navigation(sets, oracle=True)
    orc = tr.model.copy()
    orc.fit_navigation_members((tr.member_nav_sets or [tr.nav_sets]), oracle=True)
    np.testing.assert_array_equal(
        orc.nav_readout.W_out, RCHC.side_by_side(oracles).nav_readout.W_out
    )
    shared = train(e1, dataclasses.replace(cfg, member_nav_data=False))
    assert len(shared.nav_sets) == len(alone.nav_sets) + 1
    assert not np.array_equal(shared.model.nav_readout.W_out, tr.model.nav_readout.W_out)


def test_memory_units_size_the_memory_reservoir_and_keep_its_connections_a_unit():
    """`memory_units` (`--memory-units`, `--set memory_units=N`) resizes the memory reservoir,
    its sparse W keeping the same expected connections a unit; a dense W stays dense, and
    without a memory reservoir a size is refused, not ignored."""
    from rcnav.experiment.config import set_setting

    mem = TINY.hierarchy.memory
    for units in (50, 200, 1600):
        got = TINY.hierarchy.with_memory_units(units).memory
        assert got.n_units == units
        assert got.connectivity * units == pytest.approx(mem.connectivity * mem.n_units)
        assert dataclasses.replace(got, n_units=mem.n_units, connectivity=mem.connectivity) == mem
    # the default's 800 units at 5 % become 1600 at 2.5 %, as screened
    big = set_setting(ExperimentConfig(), "memory_units", "1600").hierarchy.memory
    assert (big.n_units, big.connectivity) == (1600, 0.025)
    dense = dataclasses.replace(TINY.hierarchy, memory=dataclasses.replace(mem, connectivity=1.0))
    assert dense.with_memory_units(300).memory.connectivity == 1
    # 5 connections a unit (100 units, 5 %) are all of 4 units' W
    assert TINY.hierarchy.with_memory_units(4).memory.connectivity == 1
    none = dataclasses.replace(TINY.hierarchy, memory=None)
    with pytest.raises(ConfigError, match="memory_units: 300 set, but hierarchy.memory is none"):
        none.with_memory_units(300)
    for bad in (0, -3, 1.5, True):
        with pytest.raises(ConfigError, match="memory_units: must be a positive integer"):
            TINY.hierarchy.with_memory_units(bad)
    with pytest.raises(ConfigError, match="memory_units: expected an integer"):
        set_setting(TINY, "memory_units", "many")


@pytest.mark.parametrize("members", [0, 1.5, True, "2"])
def test_nav_members_must_be_a_positive_integer(members):
    with pytest.raises(ConfigError, match="ExperimentConfig.nav_members"):
        dataclasses.replace(TINY, nav_members=members)
    h = dataclasses.replace(TINY.hierarchy, nav_members=2)
    with pytest.raises(ConfigError, match="ExperimentConfig.hierarchy.nav_members"):
        dataclasses.replace(TINY, hierarchy=h)


def test_redraw_navigation_keeps_localization_and_is_deterministic(e1):
    from rcnav.rchc.config import HierarchyConfig
    from rcnav.rchc.model import RCHC

    m = RCHC.create(e1, HierarchyConfig(seed=3))
    a, b = m.redraw_navigation(2), m.redraw_navigation(2)
    assert a.loc is m.loc and a.config.nav_draw == 2 and a.nav_readout is None
    np.testing.assert_array_equal(a.nav.W, b.nav.W)
    assert not np.array_equal(a.nav.W_in, m.nav.W_in)
    assert not np.array_equal(a.mem.W_in, m.mem.W_in)
    direct = RCHC.create(e1, HierarchyConfig(seed=3, nav_draw=2))
    np.testing.assert_array_equal(direct.mem.W_in, a.mem.W_in)
    np.testing.assert_array_equal(direct.loc.W_in, m.loc.W_in)


def test_warmup_option_reaches_every_closed_loop_drive(e1, monkeypatch):
    """`ExperimentConfig.warmup` (and `--warmup`) is what the evaluation's drives are given."""
    from rcnav.cli import build_parser, experiment_config
    from rcnav.experiment import evaluation
    from rcnav.experiment.closed_loop import ClosedLoopResult
    from rcnav.rchc.config import HierarchyConfig

    argv = ["reproduce", "--world", "e1", "--out", "x", "--warmup", "controller"]
    cfg = experiment_config(build_parser().parse_args(argv))
    assert cfg.warmup == "controller" and ExperimentConfig().warmup == "supervisor"
    with pytest.raises(ConfigError, match="warmup"):
        ExperimentConfig(warmup="robot")
    seen = []

    def spy(model, n_runs, **kw):
        seen.append((kw.get("warmup"), kw.get("supervisor")))
        return ClosedLoopResult(runs=[])

    monkeypatch.setattr(evaluation, "closed_loop", spy)
    model = RCHC.create(e1, HierarchyConfig(seed=1))
    cfg = dataclasses.replace(cfg, kidnap_runs=2, oracle=True)
    evaluation.evaluate(model, cfg, None, seed=0, workers=1)
    # navigation, oracle, from any room, and a kidnapping drive a protocol
    assert len(seen) == 5 and all(w == "controller" for w, _ in seen)
    assert all(s == cfg.supervisor for _, s in seen)


def test_an_ablation_that_cannot_apply_is_refused_before_any_output(e1, tmp_path):
    """`large_nav_memory` without a memory reservoir: refused up front, naming the variant;
    `no_nav_memory` drops a resized memory reservoir too."""
    from rcnav.experiment.ablations import ABLATIONS
    from rcnav.experiment.reproduce import reproduce

    none = dataclasses.replace(TINY, hierarchy=dataclasses.replace(TINY.hierarchy, memory=None))
    out = tmp_path / "out"
    with pytest.raises(ConfigError, match="'large_nav_memory' does not apply.*memory_units"):
        reproduce(e1, out, none, ablations=("large_nav_memory",))
    assert not out.exists()
    sized = dataclasses.replace(TINY, hierarchy=TINY.hierarchy.with_memory_units(300))
    dropped = ABLATIONS["no_nav_memory"][1](sized)
    assert dropped.hierarchy.memory is None


def test_every_ablation_gives_a_valid_config_that_differs_from_the_defaults():
    from rcnav.experiment.ablations import ABLATIONS

    base = ExperimentConfig()
    for name, (text, fn) in ABLATIONS.items():
        c = fn(base)
        assert isinstance(c, ExperimentConfig) and text, name
        assert c != base, name
    assert ABLATIONS["one_recovery_round"][1](base).recovery_rounds == 1 != base.recovery_rounds


def test_a_new_run_removes_an_earlier_runs_model_and_figures_first(tmp_path):
    """An interrupted reproduce must not leave an earlier run's model for `evaluate` to take."""
    from rcnav.experiment.report import FIGURES, REPORT_FILES
    from rcnav.experiment.reproduce import MODEL_FILES, start_output_dir

    out = tmp_path / "out"
    out.mkdir()
    old = [*REPORT_FILES, *MODEL_FILES, *FIGURES, "notes.txt"]
    for name in old:
        (out / name).write_text("old")
    start_output_dir(out)
    assert sorted(p.name for p in out.iterdir()) == ["notes.txt"]  # not rcnav's: left alone


def test_kidnap_protocols_are_chosen_by_name(e1):
    """`--kidnap-protocols` (a short form of --set) picks the kidnapping drives; a protocol
    that does not exist, none at all or one twice is refused, naming the field."""
    from rcnav.cli import build_parser, experiment_config

    argv = ["reproduce", "--world", "e1", "--out", "x", "--kidnap-protocols", "paper"]
    assert experiment_config(build_parser().parse_args(argv)).kidnap_protocols == ("paper",)
    assert ExperimentConfig().kidnap_protocols is None  # auto
    assert ExperimentConfig().resolve(e1).kidnap_protocols == ("paper", "random")
    for bad in (("corridor",), (), ("paper", "paper"), "paper"):
        with pytest.raises(ConfigError, match="ExperimentConfig.kidnap_protocols"):
            ExperimentConfig(kidnap_protocols=bad)


def test_the_paper_kidnapping_needs_three_goal_rooms(tmp_path, two_room_text):
    """In a world of two goal rooms the paper's protocol has nowhere to put the robot: auto
    leaves it out, asking for it is refused, naming the field and the world."""
    from rcnav.env.world import load_world

    world = load_world(_user_world(tmp_path, two_room_text))
    assert ExperimentConfig().resolve(world).kidnap_protocols == ("random",)
    with pytest.raises(ConfigError, match="kidnap_protocols: 'paper' needs three goal rooms"):
        ExperimentConfig(kidnap_protocols=("paper",)).resolve(world)
    none = ExperimentConfig(kidnap_protocols=("paper",), kidnap_runs=0).resolve(world)
    assert none.kidnap_protocols == ("paper",)


@pytest.mark.parametrize(
    "extra, says",
    [
        (["--kidnap-protocols", "corridor"], "kidnap_protocols"),
        (["--kidnap-runs", "-1"], "--kidnap-runs"),
        (["--kidnap-protocols", "paper"], "'paper' needs three goal rooms"),
    ],
)
def test_bad_kidnapping_options_exit_2_before_any_output(
    tmp_path, capsys, two_room_text, extra, says
):
    """A protocol that does not exist, a negative count, or the paper's protocol in a world of
    two goal rooms: one line naming it, exit 2, no output folder."""
    out = tmp_path / "out"
    try:
        code = _reproduce(out, _user_world(tmp_path, two_room_text), *extra)
    except SystemExit as e:  # argparse's own refusal
        code = e.code
    assert code == 2
    err = capsys.readouterr().err.strip()
    assert says in err and len(err.splitlines()) == 1
    assert not out.exists()


def test_the_drive_from_any_room_covers_every_pair_once(e1_run):
    """With as many runs as (start, goal) pairs, a robot done with its share takes no more
    pairs, so each pair is driven once (the supervisor's drives to the starts do not time out)."""
    from rcnav.env.world import load_world
    from rcnav.experiment.closed_loop import closed_loop

    out, rc, _ = e1_run
    assert rc == 0
    world = load_world("e1")
    model = RCHC.load(out / "model.npz", world)
    pairs = {(int(a), int(g)) for a in world.room_ids for g in world.goal_rooms if a != g}
    res = closed_loop(model, len(pairs), seed=5, n_robots=3, any_start=True)
    assert sorted((r.start_room, r.goal) for r in res.runs) == sorted(pairs)
