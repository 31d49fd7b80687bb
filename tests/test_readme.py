"""The README's Python example runs as written and does what its comments say."""

from __future__ import annotations

import ast
import contextlib
import io
import textwrap
from pathlib import Path

import numpy as np

from rcnav.env.world import load_world
from rcnav.rchc.controller import Controller
from rcnav.rchc.model import RCHC

README = Path(__file__).resolve().parents[1] / "README.md"


def python_example(text: str, heading: str = "## From Python") -> str:
    """The first 4-space-indented block after `heading` in a Markdown text, dedented."""
    lines = text.split("\n")
    i = lines.index(heading) + 1
    while not lines[i].startswith("    "):
        i += 1
    block = []
    while i < len(lines) and (lines[i].startswith("    ") or not lines[i].strip()):
        block.append(lines[i])
        i += 1
    return textwrap.dedent("\n".join(block)).strip() + "\n"


def test_python_example_is_extracted_whole() -> None:
    text = "## From Python\n\nintro\n\n    a = 1\n\n    b = 2\ntext after\n\n    c = 3\n"
    assert python_example(text) == "a = 1\n\nb = 2\n"


def test_readme_python_example_runs(tmp_path: Path, monkeypatch) -> None:
    code = python_example(README.read_text(encoding="utf-8"))
    ast.parse(code)  # a syntax error is reported as one, not as a failed run
    monkeypatch.chdir(tmp_path)
    out = io.StringIO()
    scope: dict = {}
    with contextlib.redirect_stdout(out):
        exec(compile(code, str(README), "exec"), scope)
    printed = out.getvalue().splitlines()
    assert len(printed) == 3, printed
    # the two-stage training localizes E1 well and drives its runs: the paper's floor is 97.5 %
    assert printed[0].startswith("current room right: ")
    assert float(printed[0].split()[-1]) > 0.95
    completed, of, runs, *_ = printed[1].split()
    assert of == "of" and int(runs) == 12 and int(completed) >= 9
    # the loop's robots are a batch of 8 with rooms of the world
    rooms = scope["sim"].state.room
    assert rooms.shape == (8,) and set(rooms.tolist()) <= set(scope["world"].room_ids.tolist())
    # the saved model reloads and acts as the trained one
    world = load_world("e1")
    loaded = RCHC.load(tmp_path / "model.npz", world)
    readings = np.random.default_rng(0).uniform(0.0, 1.0, (40, 3, 8))
    a, b = Controller(scope["model"], 3), Controller(loaded, 3)
    goal = np.array([1, 2, 3])
    for r in readings:
        np.testing.assert_array_equal(a.act(r, goal), b.act(r, goal))
