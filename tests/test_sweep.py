"""`rcnav sweep`: variants from grids, cells on Ray or local processes equal to direct runs,
resuming, interruption, the paired summary against a variant or a record file."""

from __future__ import annotations

import json
import math
import os
import shutil
import signal
import subprocess
import sys
import time
from functools import partial

import pytest

from rcnav.cli import main
from rcnav.env.world import load_world
from rcnav.errors import ConfigError
from rcnav.experiment import paired, sweep
from rcnav.experiment.cells import TIMING_KEYS, run_cell
from rcnav.experiment.config import ExperimentConfig, set_setting
from rcnav.experiment.sweep_report import summarize, summary_markdown

#: a cell of seconds: tiny reservoirs and recordings, two runs a drive, no kidnapping
TINY = [
    ("loc_samples", "12000"),
    ("nav_samples", "8000"),
    ("test_samples", "3000"),
    ("start_samples", "3000"),
    ("recovery_rounds", "0"),
    ("kidnap_runs", "0"),
    ("any_start_runs", "0"),
    ("hierarchy.loc.n_units", "60"),
    ("hierarchy.nav.n_units", "40"),
    ("memory_units", "40"),
]
GRID = ("hierarchy.nav.spectral_radius", ["0.8"])
RUNS = 2


def tiny_config() -> ExperimentConfig:
    cfg = ExperimentConfig.quick()
    for path, text in TINY:
        cfg = set_setting(cfg, path, text)
    return cfg


def untimed(row: dict) -> dict:
    return {k: v for k, v in row.items() if k not in (*TIMING_KEYS, "variant", "key")}


@pytest.fixture(scope="module")
def world():
    return load_world("e1")


@pytest.fixture(scope="module")
def cells(world):
    return sweep.plan(world, sweep.variants(tiny_config(), [GRID]), [0, 1], RUNS)


@pytest.fixture(scope="module")
def ray_sweep(tmp_path_factory, world, cells):
    """The 2-seed, 2-variant sweep on a local Ray instance: interrupted after its first cell,
    resumed, then run once more; (folder, cells run by each call)."""
    ray = pytest.importorskip("ray")
    out = tmp_path_factory.mktemp("sweep")
    ran: list[list[str]] = [[], [], []]

    def stop_after_one(cell, row):
        ran[0].append(cell.key)
        raise KeyboardInterrupt

    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
    try:
        with pytest.raises(KeyboardInterrupt):
            sweep.run_sweep(world, cells, out, "ray", 2, progress=False, on_cell=stop_after_one)
        for k in (1, 2):
            sweep.run_sweep(
                world, cells, out, "ray", 2, progress=False, on_cell=partial(_note, ran[k])
            )
    finally:
        ray.shutdown()
    return out, ran


def exit_code(argv: list[str]) -> int:
    """`rcnav ARGV`'s exit status (a parse error exits at once, 2)."""
    try:
        return main(argv)
    except SystemExit as e:
        return int(e.code)


def _note(keys: list[str], cell, row) -> None:
    keys.append(cell.key)


def test_seed_ranges():
    assert sweep.seed_range("3") == [0, 1, 2]
    assert sweep.seed_range("4-6") == [4, 5, 6]
    assert sweep.seed_range("7-7") == [7]
    for bad in ("0", "5-3", "x", "-1", "1-", "0-20000"):
        with pytest.raises(ConfigError, match="--seeds"):
            sweep.seed_range(bad)


def test_grids_give_the_baseline_and_every_combination():
    base = ExperimentConfig()
    grids = [sweep.parse_grid("hierarchy.nav.spectral_radius=0.4,0.6"), ("perturb", ["false"])]
    vs = sweep.variants(base, grids)
    assert [v.name for v in vs] == [
        "defaults",
        "hierarchy.nav.spectral_radius=0.4 perturb=false",
        "hierarchy.nav.spectral_radius=0.6 perturb=false",
    ]
    assert vs[0].config == base
    assert vs[2].config.hierarchy.nav.spectral_radius == 0.6 and not vs[2].config.perturb
    assert vs[2].config.hierarchy.loc == base.hierarchy.loc


@pytest.mark.parametrize(
    "grid, message",
    [
        ("nonsense=1,2", "--grid nonsense: unknown field"),
        ("seed=1,2", "set by the sweep's --seeds"),
        ("nav_runs=3", "--runs"),
        ("perturb", "expected PATH=V1,V2"),
        ("perturb=true,", "expected PATH=V1,V2"),
        ("hierarchy.nav.spectral_radius=big", "spectral_radius"),
    ],
)
def test_bad_grids_are_refused_before_any_work(grid, message):
    with pytest.raises(ConfigError, match=message):
        sweep.variants(ExperimentConfig(), [sweep.parse_grid(grid)])


def test_a_cell_key_names_world_configuration_seed_and_runs(world):
    cfg = ExperimentConfig()
    key = sweep.cell_key(world, cfg, 0, 63)
    assert key == sweep.cell_key(world, ExperimentConfig(), 0, 63)
    others = {
        sweep.cell_key(world, cfg, 1, 63),
        sweep.cell_key(world, cfg, 0, 10),
        sweep.cell_key(load_world("e2"), cfg, 0, 63),
        sweep.cell_key(world, set_setting(cfg, "perturb", "false"), 0, 63),
    }
    assert key not in others and len(others) == 4


def test_sweep_cells_equal_direct_runs_and_resume(ray_sweep, world, cells):
    out, ran = ray_sweep
    assert len(ran[0]) == 1  # stopped after its first cell
    assert sorted(ran[0] + ran[1]) == sorted(c.key for c in cells)  # the rest, once each
    assert ran[2] == []  # nothing left to run
    rows = [json.loads(line) for line in (out / sweep.CELLS).read_text().splitlines()]
    assert len(rows) == len(cells) == 4
    by_key = {r["key"]: r for r in rows}
    for c in cells:  # bit-identical to the cell run here, on its own
        direct = run_cell(world, c.variant.config, c.seed, c.runs)
        assert untimed(by_key[c.key]) == untimed(direct)
        assert by_key[c.key]["variant"] == c.variant.name


def test_local_processes_give_the_same_cells(ray_sweep, world, cells, tmp_path, monkeypatch):
    out, _ = ray_sweep
    monkeypatch.setitem(sys.modules, "ray", None)  # as without the extra
    assert sweep.choose_engine("auto", None) == "local"
    with pytest.raises(ConfigError, match=r"rcnav\[sweep\]"):
        sweep.choose_engine("ray", None)
    two = [c for c in cells if c.seed == 1]
    done = sweep.run_sweep(world, two, tmp_path, "auto", 2, progress=False)
    ray_rows = sweep.done_cells(out)
    assert {k: untimed(v) for k, v in done.items()} == {
        c.key: untimed(ray_rows[c.key]) for c in two
    }


def test_a_cut_off_line_is_skipped_and_the_next_one_starts_on_its_own(ray_sweep, tmp_path):
    out, _ = ray_sweep
    text = (out / sweep.CELLS).read_text()
    lines = text.splitlines()
    (tmp_path / sweep.CELLS).write_text("\n".join(lines[:2]) + "\n" + lines[2][:40])
    assert len(sweep.done_cells(tmp_path)) == 2
    sweep.append_record(tmp_path / sweep.CELLS, json.loads(lines[3]))
    assert len(sweep.done_cells(tmp_path)) == 3


def test_the_summary_pairs_each_variant_with_the_baseline(ray_sweep, cells):
    out, _ = ray_sweep
    done = sweep.done_cells(out)
    s = summarize("e1", cells, done)
    base, var = s["variants"]
    assert base["variant"] == "defaults" and "paired" not in base
    completed: dict[str, list[int]] = {}
    for c in cells:  # seeds in order within each variant
        completed.setdefault(c.variant.name, []).append(paired.score(done[c.key])[0])
    diffs = [a - b for a, b in zip(completed[var["variant"]], completed["defaults"], strict=True)]
    assert var["paired"]["diffs"] == diffs
    assert var["completed"]["mean"] == pytest.approx(sum(completed[var["variant"]]) / 2)
    mean = sum(diffs) / 2
    se = math.sqrt(sum((d - mean) ** 2 for d in diffs) / 2)
    assert var["paired"]["per_seed_mean"] == round(mean, 3)
    assert var["paired"]["per_seed_se"] == round(se, 3)


def test_the_command_writes_summary_and_figure_and_takes_a_record_as_baseline(
    ray_sweep, tmp_path, capsys
):
    out, _ = ray_sweep
    d = tmp_path / "sweep"
    shutil.copytree(out, d)  # every cell is there: the command only summarizes
    sets = [a for path, text in TINY for a in ("--set", f"{path}={text}")]
    argv = ["sweep", "--world", "e1", "--seeds", "0-1", "--quick", *sets, "--runs", str(RUNS)]
    argv += ["--grid", f"{GRID[0]}={','.join(GRID[1])}", "--out", str(d), "--quiet"]
    assert main(argv) == 0
    s = json.loads((d / "summary.json").read_text())
    assert [v["variant"] for v in s["variants"]] == ["defaults", f"{GRID[0]}=0.8"]
    assert (d / "paired.png").stat().st_size > 0 and "| defaults |" in (
        d / "summary.md"
    ).read_text()
    assert "completed a seed" in capsys.readouterr().out
    # against a record file: here the sweep's own cells of the baseline variant
    record = tmp_path / "record.jsonl"
    rows = sorted(
        (r for r in sweep.done_cells(out).values() if r["variant"] == "defaults"),
        key=lambda r: r["seed"],
    )
    grid_rows = sorted(
        (r for r in sweep.done_cells(out).values() if r["variant"] != "defaults"),
        key=lambda r: r["seed"],
    )
    record.write_text("".join(json.dumps(r) + "\n" for r in rows))
    assert main([*argv, "--baseline", str(record)]) == 0
    s = json.loads((d / "summary.json").read_text())
    assert s["baseline"] == "record.jsonl"
    [v] = s["variants"]  # the record stands for the defaults variant
    assert v["variant"] == f"{GRID[0]}=0.8"
    want = [
        paired.score(var)[0] - paired.score(r)[0] for r, var in zip(rows, grid_rows, strict=True)
    ]
    assert v["paired"]["diffs"] == want


@pytest.mark.parametrize(
    "extra, message",
    [
        (["--seeds", "3-1"], "--seeds: expected K"),
        (["--seeds", "2", "--grid", "perturb"], "--grid"),
        (["--seeds", "2", "--set", "seed=4"], "--set seed: set by the sweep's --seeds"),
        (["--seeds", "2", "--nav-runs", "4"], "--runs"),
        (["--seeds", "2", "--baseline", "nothing"], "--baseline 'nothing'"),
    ],
)
def test_bad_input_exits_2_with_one_line_and_writes_nothing(extra, message, tmp_path, capsys):
    d = tmp_path / "out"
    assert exit_code(["sweep", "--world", "e1", "--quick", "--out", str(d), *extra]) == 2
    err = capsys.readouterr().err.strip()
    assert message in err and len(err.splitlines()) == 1
    assert not d.exists()


def test_the_engine_named_without_ray_says_how_to_install_it(tmp_path, capsys, monkeypatch):
    monkeypatch.setitem(sys.modules, "ray", None)
    argv = ["sweep", "--seeds", "1", "--quick", "--out", str(tmp_path / "o"), "--engine", "ray"]
    assert main(argv) == 2
    assert 'pip install "rcnav[sweep]"' in capsys.readouterr().err


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="fork and signals")
def test_ctrl_c_stops_the_command_and_keeps_the_finished_cells(tmp_path):
    d = tmp_path / "out"
    sets = [a for path, text in TINY for a in ("--set", f"{path}={text}")]
    argv = ["sweep", "--seeds", "6", "--quick", *sets, "--runs", str(RUNS), "--engine", "local"]
    proc = subprocess.Popen(
        [sys.executable, "-m", "rcnav.cli", *argv, "--workers", "2", "--out", str(d)],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        start_new_session=True,  # its own process group, as a shell gives a command
    )
    try:
        end = time.monotonic() + 300
        while time.monotonic() < end and not sweep.done_cells(d) and proc.poll() is None:
            time.sleep(0.2)
        os.killpg(proc.pid, signal.SIGINT)
        out, err = proc.communicate(timeout=30)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.communicate()
    assert proc.returncode == 130, err
    assert "Traceback" not in err and err.strip().endswith("rcnav: interrupted")
    assert "the same command resumes" in out
    lines = (d / sweep.CELLS).read_text().splitlines()
    assert 1 <= len(lines) < 6 and all(json.loads(line)["key"] for line in lines)
    assert not (d / "summary.json").exists()


def test_reproduce_takes_a_seed_range_too(tmp_path, capsys):
    assert sweep.seed_span("3", None) == (None, 3)  # from --seed (default 0) on
    assert sweep.seed_span("4-6", None) == (4, 3)
    assert sweep.seed_span("4-6", 4) == (4, 3)
    with pytest.raises(ConfigError, match="--seed 5 disagrees"):
        sweep.seed_span("4-6", 5)
    for bad in (["--seeds", "6-4"], ["--seeds", "0-2", "--seed", "1"]):
        d = tmp_path / "r"
        assert exit_code(["reproduce", "--quick", "--out", str(d), *bad]) == 2
        assert len(capsys.readouterr().err.strip().splitlines()) == 1 and not d.exists()


def test_the_summary_has_kidnapping_where_the_cells_drove_it(world):
    chosen = sweep.variants(ExperimentConfig(), [("perturb", ["false"])])
    cells = sweep.plan(world, chosen, [0, 1, 2], 10)

    def row(c, k):
        completed = 8 + c.seed + (c.variant.name != "defaults")
        out = {"seed": c.seed, "runs": 10, "loc": [0.9, 0.8], "closed_loop_loc": 0.7}
        out.update(dev=[completed, completed, 0], held_out=[[10, 10, 0], [10, 9, 1]])
        return (
            {**out, "key": c.key, "kidnapping": [k, 12]} if k is not None else {**out, "key": c.key}
        )

    done = {c.key: row(c, c.seed * 3 if c.variant.name == "defaults" else None) for c in cells}
    s = summarize("e1", cells, done)
    base, var = s["variants"]
    assert base["kidnapping"]["mean"] == pytest.approx((0 + 3 + 6) / 12 / 3, abs=1e-4)
    assert "kidnapping" not in var  # its cells drove none: absent, not zero
    assert var["paired"]["diffs"] == [1, 1, 1] and var["paired"]["better"] == 3
    assert base["collisions"]["mean"] == 1 and base["runs_per_seed"] == 30
    text = summary_markdown(s)
    assert "| defaults | 3 | 30 |" in text and "+1.00 +- 0.00 (3 / 0" in text
