"""Progress output: bars on a terminal, plain whole lines elsewhere (no '\\r', no escapes)."""

from __future__ import annotations

import io
import re

from rcnav import progress
from rcnav.teacher.recording import record

ESCAPES = re.compile(r"[\r\x1b\x08]")


class _Terminal(io.StringIO):
    def isatty(self) -> bool:
        return True


def test_a_recording_off_a_terminal_writes_plain_lines(e1, monkeypatch):
    err = io.StringIO()
    monkeypatch.setattr("sys.stderr", err)
    record(e1, 600, n_robots=2, seed=1, progress=True, desc="data: a test")
    text = err.getvalue()
    assert not ESCAPES.search(text), repr(text)
    lines = text.splitlines()
    assert lines[0] == "data: a test: started (300 step)"
    assert lines[-1].startswith("data: a test: done, 300/300 step (100 %) in ")


def test_on_a_terminal_the_bar_is_tqdm(monkeypatch):
    from tqdm.auto import tqdm

    err = _Terminal()
    monkeypatch.setattr("sys.stderr", err)
    bar = progress.progress_bar(total=3, desc="x")
    assert isinstance(bar, tqdm)
    bar.update(3)
    bar.close()
    assert "\r" in err.getvalue()  # the case the plain lines exist for


def test_plain_lines_are_rate_limited():
    out = io.StringIO()
    slow = progress.PlainProgress(total=100, desc="s", unit="run", interval=3600.0, file=out)
    every = progress.PlainProgress(total=100, desc="e", unit="run", interval=0.0, file=out)
    for _ in range(100):
        slow.update()
        every.update()
    slow.close()
    every.close()
    every.close()  # a second close writes nothing
    lines = out.getvalue().splitlines()
    assert [x for x in lines if x.startswith("s:")][1:] == [lines[-2]]  # start and done only
    assert sum(x.startswith("e:") for x in lines) == 1 + 100 + 1
    assert "e: 50/100 run (50 %)" in out.getvalue()


def test_iteration_and_a_disabled_bar(monkeypatch):
    err = io.StringIO()
    monkeypatch.setattr("sys.stderr", err)
    assert list(progress.progress_bar(range(4), desc="it", disable=True)) == [0, 1, 2, 3]
    assert err.getvalue() == ""
    assert list(progress.progress_bar(range(4), desc="it")) == [0, 1, 2, 3]
    assert err.getvalue().splitlines()[-1].startswith("it: done, 4/4 it (100 %)")


def test_note_is_a_line_and_can_be_off(monkeypatch):
    err = io.StringIO()
    monkeypatch.setattr("sys.stderr", err)
    progress.note("fit localization")
    progress.note("not shown", enabled=False)
    assert err.getvalue() == "fit localization\n"


def test_training_says_what_it_is_doing(e1, monkeypatch):
    import dataclasses

    from rcnav.experiment.config import ExperimentConfig
    from rcnav.experiment.training import train
    from rcnav.rchc.config import HierarchyConfig

    h = HierarchyConfig()
    small = dataclasses.replace(
        h,
        loc=dataclasses.replace(h.loc, n_units=100),
        nav=dataclasses.replace(h.nav, n_units=50),
        memory=dataclasses.replace(h.memory, n_units=50),
    )
    cfg = ExperimentConfig.quick(
        loc_samples=4_000,
        nav_samples=2_000,
        test_samples=1_000,
        start_samples=500,
        recovery_rounds=1,
        recovery_samples=5_000,
        hierarchy=small,
    )
    err = io.StringIO()
    monkeypatch.setattr("sys.stderr", err)
    train(e1, cfg, progress=True, workers=1)
    text = err.getvalue()
    assert not ESCAPES.search(text)
    lines = text.splitlines()
    stages = ["fit localization", "fit navigation", "recovery round 1: refit navigation"]
    assert [x for x in lines if x in stages] == stages
    assert "data: recovery round 1: started (2500 step)" in lines
