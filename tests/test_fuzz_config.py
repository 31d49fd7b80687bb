"""Fuzz of the configuration and the command line, built on the configuration's own ranges:
every ranged field set out of range, and every numeric flag given nonsense, is refused with exit
2 and one line naming it, before any output. RCNAV_FUZZ_EXAMPLES=N raises the example count."""

from __future__ import annotations

import argparse
import contextlib
import io
import os

from hypothesis import given, settings
from hypothesis import strategies as st

from rcnav.cli import build_parser, main
from rcnav.configio import ranged_fields
from rcnav.experiment.config import ExperimentConfig

EXAMPLES = int(os.environ.get("RCNAV_FUZZ_EXAMPLES", "0"))


PATHS = ranged_fields(ExperimentConfig)


def _outside(bounds: tuple) -> st.SearchStrategy[str]:
    lo, hi, closed = (*bounds, True) if len(bounds) == 2 else bounds
    below = st.floats(max_value=float(lo), allow_nan=False, exclude_max=closed)
    above = st.floats(min_value=float(hi), allow_nan=False, exclude_min=True)
    huge = st.integers(min_value=int(min(hi, 2**63)) + 1, max_value=10**40).map(str)
    bad = st.sampled_from(["nan", "inf", "-inf", "x", "", "1e309", "--1", "0x10", "[1]"])
    return st.one_of(below.map(repr), above.map(repr), huge, bad)


def _run(argv: list[str]) -> tuple[int, str]:
    err = io.StringIO()
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
        try:
            code = main(argv)
        except SystemExit as e:  # refused by the argument parser
            code = e.code
    return code, err.getvalue()


def _refused(code: int, text: str, name: str) -> None:
    assert code == 2, (code, text)
    assert text.count("\n") == 1 and "Traceback" not in text, text
    assert name in text, (name, text)


def test_every_ranged_field_is_found():
    names = {p for p, _ in PATHS}
    assert {"loc_samples", "hierarchy.loc.n_units", "hierarchy.memory.leak_rate"} <= names
    assert {"supervisor.speed", "loc_supervisor.noise_turn"} <= names


@settings(max_examples=EXAMPLES or 120, deadline=None)
@given(st.data())
def test_a_field_out_of_its_range_exits_2_naming_it(data):
    path, bounds = data.draw(st.sampled_from(PATHS))
    value = data.draw(_outside(bounds))
    code, text = _run(["config", "show", "--bare", "--set", f"{path}={value}"])
    _refused(code, text, path.rsplit(".", 1)[-1])


def _numeric_flags() -> list[tuple[str, str, argparse.Action]]:
    """(command, flag, action) of every option whose value is parsed as a number."""
    parser = build_parser()
    sub = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    out = []
    todo = list(sub.choices.items())
    while todo:
        name, p = todo.pop()
        for a in p._actions:
            if isinstance(a, argparse._SubParsersAction):
                todo += [(f"{name} {k}", v) for k, v in a.choices.items()]
            elif a.option_strings and (a.type is int or getattr(a.type, "__name__", "") == "parse"):
                out.append((name, a.option_strings[0], a))
    return out


FLAGS = _numeric_flags()
REQUIRED = {
    "reproduce": ["--out", "OUT"],
    "evaluate": ["--model", "M", "--world", "e1"],
    "drive": ["--model", "M", "--world", "e1", "--start", "1", "--goal", "3", "--out", "x.png"],
    "generate": ["--world", "e1", "--out", "OUT"],
    "dataset show": ["D.npz", "--out", "x.png"],
    "config show": [],
    "world generate": ["--rooms", "2x2", "--out", "OUT"],
    "sweep": ["--seeds", "1", "--out", "OUT"],
}


def test_the_numeric_flags_are_found():
    flags = {f for _, f, _ in FLAGS}
    assert {"--seeds", "--workers", "--samples", "--nav-runs", "--animate", "--seed"} <= flags


@settings(max_examples=EXAMPLES or 80, deadline=None)
@given(st.data())
def test_a_numeric_flag_out_of_range_exits_2_naming_it(tmp_path_factory, data):
    command, flag, _ = data.draw(st.sampled_from(FLAGS))
    value = data.draw(
        st.one_of(
            st.sampled_from(["-1", "x", "", "1.5", "nan", str(10**30), "9" * 5000]),
            st.integers(max_value=-1).map(str),
            st.integers(min_value=2**63).map(str),
        )
    )
    out = tmp_path_factory.mktemp("f") / "OUT"
    extra = [str(out) if x == "OUT" else x for x in REQUIRED[command]]
    code, text = _run([*command.split(), *extra, f"{flag}={value}"])
    if flag in ("--start", "--goal") and code == 2:  # checked against the world's rooms
        assert text.count("\n") == 1
        return
    _refused(code, text, flag.lstrip("-").split("-")[0])
    assert not out.exists()
