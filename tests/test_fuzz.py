"""Fuzzing the files a user gives rcnav: world TOMLs, datasets and models.

Property: a mutated file either loads, or the library raises its own error (an RcnavError) with a
one-line message naming the file; through the CLI it exits 2 with one line on stderr, no
traceback, and no file at the target name. No case hangs (a generous alarm guards each) and none
warns (warnings are errors here). RCNAV_FUZZ_EXAMPLES=N raises every test's example count to N
for a long run; `--hypothesis-show-statistics` reports what the cases did.
"""

from __future__ import annotations

import contextlib
import copy
import io
import json
import math
import os
import shutil
import signal
import tempfile
import tomllib
import warnings
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, event, given, settings
from hypothesis import strategies as st
from independent import write_signed_sidecar

from rcnav.cli import main
from rcnav.env.world import builtin_world_path, load_world
from rcnav.errors import RcnavError
from rcnav.esn.reservoir import ESN_FORMAT_VERSION, ESN_KIND
from rcnav.experiment.drive import drive
from rcnav.fileio import file_sha256, load_bundle, save_bundle
from rcnav.rchc.model import RCHC
from rcnav.teacher.recording import DATASET_KIND, DATASET_VERSION, load_dataset, record

EXAMPLES = int(os.environ.get("RCNAV_FUZZ_EXAMPLES", "0"))
#: a case running longer than this hangs (a guard, not a measure of speed)
CASE_LIMIT_S = 30
HEADER = ("kind", "format_version", "npz_sha256", "meta_sha256")


def fuzz(default: int):
    """Hypothesis settings: `default` examples, or RCNAV_FUZZ_EXAMPLES where set."""
    return settings(
        max_examples=EXAMPLES or default,
        deadline=None,
        derandomize=not EXAMPLES,  # CI runs the same cases each time; a long run explores
        database=None,
        suppress_health_check=(HealthCheck.too_slow, HealthCheck.data_too_large),
    )


# --------------------------------------------------------------------------- the property


@contextlib.contextmanager
def guarded() -> Iterator[None]:
    """Warnings as errors, and a TimeoutError after CASE_LIMIT_S."""

    def alarm(signum, frame):
        raise TimeoutError(f"case ran over {CASE_LIMIT_S} s")

    old = signal.signal(signal.SIGALRM, alarm)
    signal.alarm(CASE_LIMIT_S)
    try:
        with warnings.catch_warnings(), np.errstate(all="raise"):
            warnings.simplefilter("error")
            yield
    finally:
        signal.alarm(0)
        signal.signal(signal.SIGALRM, old)


def one_line(msg: str, *names: str) -> None:
    assert msg and "\n" not in msg and len(msg) < 2000, msg
    assert "Traceback" not in msg
    assert any(n in msg for n in names), (names, msg)


def library(fn, *names: str):
    """fn() under the guard: its result, or None after an RcnavError whose message is one line
    naming one of `names`."""
    with guarded():
        try:
            return fn()
        except RcnavError as e:
            event(f"refused: {type(e).__name__}")
            one_line(str(e), *names)
            return None


def cli(argv: list[str], target: Path | None, *names: str) -> int:
    """rcnav's exit code for argv: 0, or 2 with one line naming one of `names` and no `target`."""
    out, err = io.StringIO(), io.StringIO()
    with guarded(), contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        code = main(argv)
    text = err.getvalue()
    assert code in (0, 2), (code, text)
    if code == 2:
        assert text.startswith("rcnav: error: ") and text.count("\n") == 1, text
        one_line(text.rstrip("\n"), *names)
        if target is not None:
            assert not target.exists(), target
            assert not [p for p in target.parent.iterdir() if p.name.startswith(".")]
    return code


# --------------------------------------------------------------------------- values


class Raw:
    """A value written as this text in TOML and JSON alike (numbers too long for str(int))."""

    def __init__(self, text: str):
        self.text = text

    def toml(self) -> str:
        return self.text

    def json(self) -> str:
        return self.text


NUMBERS = st.one_of(
    st.sampled_from([math.nan, math.inf, -math.inf, 1e308, -1e308, 1e6 + 1, 0.0, -1.0, 1e-300]),
    st.sampled_from([10**400, -(10**30), 2**63, 0, -1]),
    st.builds(Raw, st.sampled_from(["9" * 5000, "-" + "1" * 4400, "1e400", "-1e999"])),
    st.floats(allow_nan=True, allow_infinity=True),
    st.integers(),
)
SCALARS = st.one_of(NUMBERS, st.booleans(), st.text(max_size=20))
VALUES = st.recursive(
    SCALARS,
    lambda inner: (
        st.lists(inner, max_size=4) | st.dictionaries(st.text(max_size=6), inner, max_size=3)
    ),
    max_leaves=8,
)


class Deep:
    """A value nested `n` levels deep, written as raw TOML or JSON text."""

    def __init__(self, n: int, table: bool):
        self.n, self.table = n, table

    def toml(self) -> str:
        if self.table:
            return "{a = " * self.n + "1" + "}" * self.n
        return "[" * self.n + "]" * self.n

    def json(self) -> str:
        if self.table:
            return '{"a": ' * self.n + "1" + "}" * self.n
        return "[" * self.n + "]" * self.n


DEEP = st.builds(Deep, st.sampled_from([40, 200, 1000, 3000, 100_000]), st.booleans())


def paths(obj, prefix: tuple = ()) -> list[tuple]:
    """Every path (keys and indices) into nested dicts and lists, the root excluded."""
    out = []
    items = (
        obj.items() if isinstance(obj, dict) else enumerate(obj) if isinstance(obj, list) else ()
    )
    for k, v in items:
        out.append((*prefix, k))
        out += paths(v, (*prefix, k))
    return out


def parent_of(doc, path: tuple):
    for k in path[:-1]:
        doc = doc[k]
    return doc


def edit_tree(data: st.DataObject, doc, numbers_only: bool = False) -> None:
    """One random edit of a parsed document: a key deleted, a value replaced by another of any
    type, a number by an extreme one, or a value by a deeply nested one."""
    all_paths = paths(doc)
    if numbers_only:
        all_paths = [
            p
            for p in all_paths
            if isinstance(parent_of(doc, p)[p[-1]], int | float)
            and not isinstance(parent_of(doc, p)[p[-1]], bool)
        ]
    if not all_paths:
        return
    path = data.draw(st.sampled_from(all_paths), label="path")
    parent = parent_of(doc, path)
    how = "number" if numbers_only else data.draw(st.sampled_from(["delete", "retype", "deep"]))
    event(f"tree edit: {how}")
    if how == "delete":
        del parent[path[-1]]
    elif how == "retype":
        parent[path[-1]] = data.draw(VALUES, label="value")
    elif how == "number":
        parent[path[-1]] = data.draw(NUMBERS, label="number")
    else:
        parent[path[-1]] = data.draw(DEEP, label="deep")


# --------------------------------------------------------------------------- worlds


def toml_value(v) -> str:
    if isinstance(v, Deep | Raw):
        return v.toml()
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        return (
            "nan" if math.isnan(v) else ("inf" if v > 0 else "-inf") if math.isinf(v) else repr(v)
        )
    if isinstance(v, str):
        return json.dumps(v)
    if isinstance(v, list):
        return "[" + ", ".join(toml_value(x) for x in v) + "]"
    if isinstance(v, dict):
        return "{" + ", ".join(f"{json.dumps(k)} = {toml_value(x)}" for k, x in v.items()) + "}"
    raise TypeError(type(v))


def to_toml(doc: dict) -> str:
    """TOML text of a world document: arrays of tables as [[tables]], the rest inline."""
    head, tables = [], []
    for k, v in doc.items():
        if isinstance(v, list) and v and all(isinstance(t, dict) for t in v):
            for t in v:
                tables.append(f"[[{json.dumps(k)}]]")
                tables += [f"{json.dumps(key)} = {toml_value(x)}" for key, x in t.items()]
        else:
            head.append(f"{json.dumps(k)} = {toml_value(v)}")
    return "\n".join(head + tables) + "\n"


WORLDS = {name: tomllib.loads(builtin_world_path(name).read_text()) for name in ("e1", "e2")}


def edit_polygon(data: st.DataObject, doc: dict) -> None:
    """Reorder or degenerate one room polygon or wall."""
    where = data.draw(st.sampled_from(["rooms", "walls"]))
    tables = doc.get(where)
    if not isinstance(tables, list) or not tables or not isinstance(tables[0], dict):
        return
    t = data.draw(st.sampled_from(tables))
    key = "polygon" if where == "rooms" else "points"
    pts = t.get(key) if isinstance(t, dict) else None
    if not isinstance(pts, list) or len(pts) < 2:
        return
    how = data.draw(
        st.sampled_from(["reverse", "rotate", "shuffle", "repeat", "two", "point", "line", "far"])
    )
    event(f"polygon edit: {how}")
    if how == "reverse":
        pts = pts[::-1]
    elif how == "rotate":
        k = data.draw(st.integers(1, len(pts) - 1))
        pts = pts[k:] + pts[:k]
    elif how == "shuffle":
        pts = data.draw(st.permutations(pts))
    elif how == "repeat":
        k = data.draw(st.integers(0, len(pts) - 1))
        pts = pts[: k + 1] + [pts[k]] + pts[k + 1 :]
    elif how == "two":
        pts = pts[:2]
    elif how == "point":
        pts = [pts[0]] * len(pts)
    elif how == "line":
        pts = [[p[0], pts[0][1]] for p in pts]
    else:
        pts = pts + [[data.draw(NUMBERS), data.draw(NUMBERS)]]
    t[key] = pts


def edit_door(data: st.DataObject, doc: dict) -> None:
    """Move a door off its wall, or make it join other rooms."""
    doors = doc.get("doors")
    if not isinstance(doors, list) or not doors or not isinstance(doors[0], dict):
        return
    d = data.draw(st.sampled_from(doors))
    if not isinstance(d, dict):
        return
    how = data.draw(st.sampled_from(["shift", "anywhere", "rooms"]))
    event(f"door edit: {how}")
    c = d.get("center")
    if how == "shift" and isinstance(c, list) and len(c) == 2:
        dx, dy = (data.draw(st.floats(-30, 30)) for _ in range(2))
        if all(isinstance(v, int | float) and not isinstance(v, bool) for v in c):
            d["center"] = [c[0] + dx, c[1] + dy]
    elif how == "anywhere":
        d["center"] = [data.draw(st.floats(-10, 400)), data.draw(st.floats(-10, 400))]
    else:
        d["rooms"] = data.draw(st.lists(st.integers(-2, 12), min_size=0, max_size=3))


def edit_tables(data: st.DataObject, doc: dict) -> None:
    """Delete, duplicate or reorder whole [[rooms]], [[doors]] or [[walls]] tables."""
    key = data.draw(st.sampled_from(["rooms", "doors", "walls"]))
    tables = doc.get(key)
    if not isinstance(tables, list) or not tables:
        return
    how = data.draw(st.sampled_from(["delete", "duplicate", "shuffle"]))
    event(f"table edit: {how}")
    k = data.draw(st.integers(0, len(tables) - 1))
    if how == "delete":
        del tables[k]
    elif how == "duplicate":
        tables.insert(k, copy.deepcopy(tables[k]))
    else:
        doc[key] = data.draw(st.permutations(tables))


def edit_bytes(data: st.DataObject, raw: bytes) -> bytes:
    """Truncate, flip bytes, or put a byte-order mark or junk in front."""
    how = data.draw(st.sampled_from(["truncate", "flip", "bom", "junk"]))
    event(f"byte edit: {how}")
    if how == "truncate":
        return raw[: data.draw(st.integers(0, max(len(raw) - 1, 0)))]
    if how == "flip" and raw:
        b = bytearray(raw)
        for _ in range(data.draw(st.integers(1, 4))):
            i = data.draw(st.integers(0, len(b) - 1))
            b[i] ^= data.draw(st.integers(1, 255))
        return bytes(b)
    if how in ("bom", "flip"):
        return b"\xef\xbb\xbf" + raw
    return data.draw(st.binary(min_size=1, max_size=8)) + raw


WORLD_EDITS = {
    "tree": lambda data, doc: edit_tree(data, doc),
    "number": lambda data, doc: edit_tree(data, doc, numbers_only=True),
    "polygon": edit_polygon,
    "door": edit_door,
    "tables": edit_tables,
}


@fuzz(80)
@given(data=st.data(), name=st.sampled_from(sorted(WORLDS)))
def test_mutated_world_files(data, name):
    doc = copy.deepcopy(WORLDS[name])
    for _ in range(data.draw(st.integers(1, 3), label="edits")):
        WORLD_EDITS[data.draw(st.sampled_from(sorted(WORLD_EDITS)), label="edit")](data, doc)
    raw = to_toml(doc).encode()
    if data.draw(st.integers(0, 4), label="bytes") == 0:
        raw = edit_bytes(data, raw)
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "fuzz.toml"
        path.write_bytes(raw)
        world = library(lambda: load_world(path), "fuzz.toml")
        event("world loads" if world is not None else "world refused")
        target = Path(tmp) / "out" / "fig.png"
        target.parent.mkdir()
        code = cli(["world", "check", str(path)], None, "fuzz.toml")
        assert code == (0 if world is not None else 2)
        if world is None:  # (drawing a valid world is not what is fuzzed here)
            assert cli(["world", "show", str(path), "--out", str(target)], target, "fuzz.toml") == 2


# --------------------------------------------------------------------------- datasets, models


def mutate_bundle(data: st.DataObject, npz: Path) -> None:
    """1-2 random damages to the bundle at `npz` (its sidecar beside it)."""
    for _ in range(data.draw(st.integers(1, 2), label="damages")):
        how = data.draw(st.sampled_from(["npz bytes", "json bytes", "sidecar", "arrays"]))
        event(f"damage: {how}")
        try:
            damage(data, npz, how)
        except RecursionError:  # an earlier damage nested the sidecar too deeply to edit
            event("damage skipped")


def damage(data: st.DataObject, npz: Path, how: str) -> None:
    side = npz.with_suffix(".json")
    if how == "npz bytes":
        npz.write_bytes(edit_bytes(data, npz.read_bytes()))
        if data.draw(st.booleans(), label="fix npz hash"):
            fix_npz_hash(npz)
    elif how == "json bytes":
        side.write_bytes(edit_bytes(data, side.read_bytes()))
    elif how == "sidecar":
        edit_sidecar(data, side)
    else:
        edit_arrays(data, npz)


def fix_npz_hash(npz: Path) -> None:
    """Make the sidecar's npz_sha256 match the npz (where the sidecar still parses)."""
    side = npz.with_suffix(".json")
    try:
        meta = json.loads(side.read_text())
        meta["npz_sha256"] = file_sha256(npz)
    except (ValueError, UnicodeDecodeError, RecursionError, TypeError):
        return
    side.write_text(dump_json(meta))


def edit_sidecar(data: st.DataObject, side: Path) -> None:
    """An edit of the sidecar's body or header; its hash left stale, deleted or made to match."""
    try:
        meta = json.loads(side.read_text())
    except (ValueError, UnicodeDecodeError, RecursionError):
        return
    if not isinstance(meta, dict):
        return
    body_paths = [p for p in paths(meta) if p[0] not in HEADER]
    if data.draw(st.booleans(), label="header edit"):
        key = data.draw(st.sampled_from(["kind", "format_version"]))
        meta[key] = data.draw(st.sampled_from([1, 2, 3, "2", True, None]) | VALUES)
    elif body_paths:
        sub = {k: v for k, v in meta.items() if k not in HEADER}
        edit_tree(data, sub)
        meta = {**{k: meta[k] for k in HEADER if k in meta}, **sub}
    hash_mode = data.draw(st.sampled_from(["stale", "deleted", "matching", "legacy"]))
    event(f"sidecar hash: {hash_mode}")
    if hash_mode == "deleted":
        meta.pop("meta_sha256", None)
    if hash_mode == "legacy":  # as a file from before the body hash
        meta.pop("meta_sha256", None)
        meta["format_version"] = 1
    text = dump_json(meta)
    if hash_mode == "matching":
        try:
            write_signed_sidecar(side, json.loads(text))
            return
        except (ValueError, RecursionError):
            pass
    side.write_text(text)


def dump_json(meta) -> str:
    """JSON text of a document that may hold Deep values."""
    deep = {}

    def plain(v):
        if isinstance(v, Deep | Raw):
            key = f"@@deep{len(deep)}@@"
            deep[key] = v.json()
            return key
        if isinstance(v, dict):
            return {k: plain(x) for k, x in v.items()}
        if isinstance(v, list):
            return [plain(x) for x in v]
        return v

    text = json.dumps(plain(meta))
    for key, value in deep.items():
        text = text.replace(json.dumps(key), value)
    return text


def edit_arrays(data: st.DataObject, npz: Path) -> None:
    """Arrays changed (values, dtype, shape, presence) and the bundle rewritten with matching
    hashes (a crafted file, as opposed to a damaged one)."""
    try:
        meta = json.loads(npz.with_suffix(".json").read_text())
        with np.load(npz, allow_pickle=False) as z:
            arrays = {k: z[k] for k in z.files}
    except Exception:
        return
    if not isinstance(meta, dict) or not arrays:
        return
    name = data.draw(st.sampled_from(sorted(arrays)), label="array")
    a = arrays[name]
    how = data.draw(st.sampled_from(["values", "dtype", "shape", "delete", "extra"]))
    event(f"array edit: {how}")
    if how == "values" and a.size:
        a = a.astype(np.float64) if a.dtype.kind not in "fc" else a.copy()
        idx = data.draw(st.lists(st.integers(0, a.size - 1), min_size=1, max_size=5))
        a.flat[idx] = data.draw(st.sampled_from([np.nan, np.inf, -np.inf, 1e300, -1e9, 2.0]))
        if data.draw(st.booleans(), label="keep dtype"):
            with np.errstate(all="ignore"):
                a = a.astype(arrays[name].dtype)
        arrays[name] = a
    elif how == "dtype":
        dtype = data.draw(st.sampled_from([np.float32, np.int64, np.bool_, np.float16]))
        with np.errstate(all="ignore"):
            arrays[name] = a.astype(dtype)
    elif how == "shape":
        arrays[name] = a[..., None] if data.draw(st.booleans()) else a.reshape(-1)[: a.size // 2]
    elif how == "delete":
        del arrays[name]
    else:
        arrays["extra"] = np.zeros(3)
    body = {k: v for k, v in meta.items() if k not in HEADER}
    save_bundle(npz, meta.get("kind"), meta.get("format_version"), arrays, body)


@pytest.fixture(scope="module")
def dataset_files(tmp_path_factory, e1) -> Path:
    out = tmp_path_factory.mktemp("fuzz_dataset")
    data = record(e1, 403, n_robots=4, seed=1)
    arrays = data.arrays()
    save_bundle(out / "d.npz", DATASET_KIND, DATASET_VERSION, arrays, data.meta)
    return out


@fuzz(50)
@given(data=st.data())
def test_damaged_dataset_files(data, dataset_files, e1):
    with tempfile.TemporaryDirectory() as tmp:
        d = Path(shutil.copytree(dataset_files, Path(tmp) / "data"))
        npz = d / "d.npz"
        mutate_bundle(data, npz)
        loaded = library(lambda: load_dataset(npz, world=e1), "d.npz", "d.json")
        event("dataset loads" if loaded is not None else "dataset refused")
        target = Path(tmp) / "out" / "fig.png"
        target.parent.mkdir()
        argv = ["dataset", "show", str(npz), "--out", str(target), "--sequences", "1"]
        code = cli([*argv, "--steps", "20"], target, "d.npz", "d.json")
        if loaded is None:
            assert code == 2
        if code == 0:
            assert target.is_file()


@fuzz(50)
@given(data=st.data())
def test_damaged_model_files(data, tiny_model_dir, e1):
    with tempfile.TemporaryDirectory() as tmp:
        d = Path(shutil.copytree(tiny_model_dir, Path(tmp) / "m"))
        mutate_bundle(data, d / "model.npz")
        names = ("model.npz", "model.json", str(d))
        model = library(lambda: RCHC.load(d, e1), *names)
        event("model loads" if model is not None else "model refused")
        if model is not None:  # it runs, or it refuses with one of its own errors
            library(lambda: drive(model, 1, 2, seed=0, warmup=False, max_steps=30), *names, "")
            return
        target = Path(tmp) / "out" / "fig.png"
        target.parent.mkdir()
        argv = ["drive", "--model", str(d), "--world", "e1", "--start", "1", "--goal", "2"]
        assert cli([*argv, "--out", str(target)], target, *names) == 2
        assert cli(["evaluate", "--model", str(d), "--world", "e1", "--quick"], None, *names) == 2


def test_the_tiny_model_and_dataset_load_unharmed(dataset_files, tiny_model_dir, e1):
    """The fuzzed bases themselves are valid (else every case would be refused for nothing)."""
    assert load_dataset(dataset_files / "d.npz", world=e1).n_sequences == 4
    arrays, _ = load_bundle(tiny_model_dir / "model.npz", ESN_KIND, ESN_FORMAT_VERSION)
    assert "localization.W" in arrays
    assert RCHC.load(tiny_model_dir, e1).world is e1
