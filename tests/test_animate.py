"""Animated drives: what `drive` and `closed_loop` keep of each step, and the GIF / MP4 files."""

from __future__ import annotations

import dataclasses
import sys

import numpy as np
import pytest
from PIL import Image

from rcnav.cli import main
from rcnav.experiment import animate
from rcnav.experiment.closed_loop import closed_loop
from rcnav.experiment.drive import drive
from rcnav.rchc.config import HierarchyConfig
from rcnav.rchc.model import RCHC
from rcnav.teacher.recording import record


@pytest.fixture(scope="module")
def model(e1):
    h = HierarchyConfig(seed=5)
    h = dataclasses.replace(
        h,
        loc=dataclasses.replace(h.loc, n_units=150),
        nav=dataclasses.replace(h.nav, n_units=80),
        memory=dataclasses.replace(h.memory, n_units=80),
    )
    data = record(e1, 8_000, n_robots=8, seed=2)
    m = RCHC.create(e1, h)
    m.fit_localization([data])
    m.fit_navigation([data])
    return m


@pytest.fixture(scope="module")
def short_drive(model):
    return drive(model, 1, 3, seed=1, max_steps=300)


@pytest.fixture(scope="module")
def model_dir(model, tmp_path_factory):
    out = tmp_path_factory.mktemp("model")
    model.save(out / "model.npz")
    return out


@pytest.fixture
def few_frames(monkeypatch):
    monkeypatch.setattr(animate, "MAX_FRAMES", 15)


def test_drive_keeps_every_step_consistent_with_its_summary(model, short_drive):
    res, rec = short_drive, short_drive["record"]
    n = res["steps"] + 1  # the take-over and every step after it
    for a, trail in ((rec.poses, (3,)), (rec.sensors, (8,)), (rec.rooms, (2,))):
        assert a.shape == (n, *trail)
    assert rec.predicted.shape == (n, 2) and rec.collisions.shape == (n,)
    np.testing.assert_array_equal(rec.poses, res["poses"])
    rooms = rec.rooms[:, 0]
    visited = [int(r) for k, r in enumerate(rooms) if k == 0 or r != rooms[k - 1]]
    assert visited == res["rooms"]
    assert rec.collisions[0] == 0 and rec.collisions[-1] == res["collisions"]
    assert (np.diff(rec.collisions) >= 0).all()
    assert (rec.goal, rec.reached) == (3, res["reached"])
    # the predictions change only where the localization module updates
    d = model.config.loc.d_t
    warm = rec.predicted[1:] != rec.predicted[:-1]
    steps = np.arange(1, n)  # controller steps taken before each row
    assert not warm.any(axis=1)[steps % d != 0].any()
    assert set(np.unique(rec.predicted)) <= set(model.world.room_ids.tolist()) | {0}


def test_closed_loop_trace_gives_each_runs_steps(model):
    plain = closed_loop(model, 3, seed=4, n_robots=2)
    res = closed_loop(model, 3, seed=4, n_robots=2, keep_trace=True)
    assert res.runs == plain.runs  # keeping the trace changes nothing
    np.testing.assert_array_equal(res.poses, plain.poses)
    assert plain.sensors is None
    d = model.config.loc.d_t
    for run in res.runs:
        rec = res.run_record(run)
        assert rec.n_steps == run.steps
        sl = slice(run.start_step, run.start_step + run.steps)
        np.testing.assert_array_equal(rec.poses, res.poses[run.robot, sl])
        assert rec.collisions[-1] == run.collisions
        assert rec.rooms[0, 0] in (run.start_room, *run.rooms[:2])
        if run.completed:
            assert rec.rooms[-1, 0] == run.goal
        # rows right after a localization update hold that update's prediction
        t = np.arange(sl.start + 1, sl.stop + 1)
        at = t % d == 0
        np.testing.assert_array_equal(rec.predicted[at], res.predicted[run.robot, t[at] // d - 1])


def test_frame_rows_subsample_and_end_on_the_last_row():
    for n, most in ((1, 150), (5, 150), (4000, 150), (149, 150), (151, 150), (301, 20)):
        rows = animate.frame_rows(n, most)
        assert rows[0] == 0 and rows[-1] == n - 1
        assert len(rows) <= most and (np.diff(rows) > 0).all()
        if n <= most:
            np.testing.assert_array_equal(rows, np.arange(n))  # every row
        else:  # evenly spaced but for the last, and not far fewer than allowed
            assert len(set(np.diff(rows[:-1]))) <= 1 and len(rows) >= most // 2


def test_a_short_drive_writes_a_gif_of_more_than_ten_frames(e1, short_drive, tmp_path):
    path = animate.save_animation(e1, short_drive["record"], tmp_path / "d.gif", max_frames=30)
    with Image.open(path) as im:
        assert im.format == "GIF"
        assert 10 < im.n_frames <= 30
    assert [p.name for p in tmp_path.iterdir()] == ["d.gif"]  # no temporary left


def test_the_room_panels_show_the_drives_record(e1, short_drive):
    rec = short_drive["record"]
    anim = animate.DriveAnimation(e1, rec, max_frames=20)
    try:
        t = np.arange(rec.n_steps) * rec.dt
        for row in (anim.rows[len(anim.rows) // 2], anim.rows[-1]):
            anim.draw(int(row))
            n = row + 1
            for col, label in ((0, "current"), (1, "previous")):
                for kind, want in (("true", rec.rooms), ("predicted", rec.predicted)):
                    line = anim.panels[f"{kind} {label}"]
                    np.testing.assert_array_equal(line.get_xdata(), t[:n])
                    np.testing.assert_array_equal(line.get_ydata(), want[:n, col])
            np.testing.assert_array_equal(anim.trail.get_xydata(), rec.poses[:n, :2])
            assert anim.body.center == tuple(rec.poses[row, :2])
        assert anim.rows[-1] == rec.n_steps - 1
    finally:
        animate.plt.close(anim.fig)


def _drive_argv(model_dir, out):
    return ["drive", "--model", str(model_dir), "--world", "e1", "--start", "1", "--goal", "3"] + [
        "--out",
        str(out),
    ]


def test_cli_drive_writes_a_gif(model_dir, tmp_path, few_frames, capsys):
    out = tmp_path / "drive.gif"
    assert main(_drive_argv(model_dir, out)) in (0, 1)
    with Image.open(out) as im:
        assert 10 < im.n_frames <= 15
    assert f"wrote {out}" in capsys.readouterr().out


def test_mp4_without_imageio_gives_the_install_hint(model_dir, tmp_path, monkeypatch, capsys):
    monkeypatch.setitem(sys.modules, "imageio_ffmpeg", None)  # import fails
    out = tmp_path / "drive.mp4"
    assert main(_drive_argv(model_dir, out)) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and 'pip install "rcnav[video]"' in err
    assert not out.exists()


@pytest.mark.parametrize("name", ["drive.txt", "drive.mov"])
def test_a_bad_suffix_is_refused_before_the_drive(model_dir, tmp_path, capsys, name):
    assert main(_drive_argv(model_dir, tmp_path / name)) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and ".gif or .mp4" in err
    assert list(tmp_path.iterdir()) == []


def test_mp4_with_the_video_extra(e1, short_drive, tmp_path):
    ffmpeg = pytest.importorskip("imageio_ffmpeg")
    path = animate.save_animation(e1, short_drive["record"], tmp_path / "d.mp4", max_frames=12)
    frames = ffmpeg.read_frames(str(path))
    meta = next(frames)
    assert meta["codec"] == "h264"
    assert sum(1 for _ in frames) == len(animate.frame_rows(short_drive["record"].n_steps, 12))


def test_cli_evaluate_animates_the_first_runs(model_dir, tmp_path, few_frames, capsys):
    out = tmp_path / "drives"
    argv = ["evaluate", "--model", str(model_dir), "--world", "e1", "--quick", "--quiet"]
    argv += ["--nav-runs", "2", "--kidnap-runs", "0", "--animate", "1", "--out", str(out)]
    assert main(argv) == 0
    assert sorted(p.name for p in out.iterdir()) == ["run_000.gif"]
    with Image.open(out / "run_000.gif") as im:
        assert im.n_frames > 10
    assert "wrote 1 animations" in capsys.readouterr().err


def test_cli_evaluate_animate_needs_an_output_folder(model_dir, capsys):
    argv = ["evaluate", "--model", str(model_dir), "--world", "e1", "--quick", "--animate", "1"]
    assert main(argv) == 2
    assert "--animate: needs --out" in capsys.readouterr().err
