"""Saved models: damaged or edited files are refused naming the file and the field."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pytest

from rcnav.cli import main
from rcnav.errors import FileFormatError
from rcnav.esn.reservoir import ESN_FORMAT_VERSION, ESN_KIND
from rcnav.fileio import load_bundle, save_bundle
from rcnav.rchc.model import RCHC

HEADER = ("kind", "format_version", "npz_sha256", "meta_sha256")


@pytest.fixture()
def model_dir(tmp_path, tiny_model_dir) -> Path:
    return Path(shutil.copytree(tiny_model_dir, tmp_path / "m"))


def resave(model_dir: Path, arrays=None, meta=None) -> None:
    """Rewrite the model with changed arrays or sidecar body and matching hashes (crafted)."""
    path = model_dir / "model.npz"
    old_arrays, old_meta = load_bundle(path, ESN_KIND, ESN_FORMAT_VERSION)
    body = {k: v for k, v in (meta or old_meta).items() if k not in HEADER}
    save_bundle(path, ESN_KIND, ESN_FORMAT_VERSION, {**old_arrays, **(arrays or {})}, body)


def cli_error(argv: list[str], capsys) -> str:
    assert main(argv) == 2
    out, err = capsys.readouterr()
    assert err.startswith("rcnav: error: ") and err.count("\n") == 1, err
    assert "Traceback" not in err
    return err


def test_tiny_model_loads(model_dir, e1):
    model = RCHC.load(model_dir, e1)
    assert model.loc.n_units == 40


@pytest.mark.parametrize(
    "array, value",
    [("localization.W", np.inf), ("navigation.readout.W_out", np.nan), ("memory.bias", -np.inf)],
)
def test_non_finite_arrays_are_refused(model_dir, e1, array, value, capsys):
    arrays, _ = load_bundle(model_dir / "model.npz", ESN_KIND, ESN_FORMAT_VERSION)
    a = arrays[array].copy()
    a.flat[3] = value
    resave(model_dir, arrays={array: a})
    with pytest.raises(FileFormatError, match=rf"model\.npz: array '{array}' has non-finite"):
        RCHC.load(model_dir, e1)
    err = cli_error(["evaluate", "--model", str(model_dir), "--world", "e1", "--quick"], capsys)
    assert f"'{array}'" in err


def test_edited_leak_rate_without_its_hash_is_refused(model_dir, e1):
    side = model_dir / "model.json"
    meta = json.loads(side.read_text())
    meta["modules"]["localization"]["reservoir"]["leak_rate"] = 0.5
    del meta["meta_sha256"]
    side.write_text(json.dumps(meta))
    with pytest.raises(FileFormatError, match=r"model\.json: field 'meta_sha256' is missing"):
        RCHC.load(model_dir, e1)


def test_missing_model_directory_is_named_as_given(tmp_path, capsys):
    missing = tmp_path / "runs" / "nope"
    err = cli_error(["evaluate", "--model", str(missing), "--world", "e1", "--quick"], capsys)
    assert err == f"rcnav: error: {missing}: no such model directory or file\n"
    err = cli_error(
        ["drive", "--model", str(missing), "--world", "e1", "--start", "1", "--goal", "2"]
        + ["--out", str(tmp_path / "d.png")],
        capsys,
    )
    assert f"{missing}: no such model directory or file" in err
    assert not (tmp_path / "d.png").exists()


def test_directory_without_a_model(tmp_path, e1):
    with pytest.raises(FileFormatError, match=r"directory holds no saved model \(model\.npz\)"):
        RCHC.load(tmp_path, e1)


@pytest.mark.parametrize("depth", [50, 100_000])
def test_deeply_nested_model_sidecar(model_dir, depth, capsys):
    side = model_dir / "model.json"
    text = side.read_text().rstrip()
    side.write_text(text[:-1] + ', "x": ' + "[" * depth + "]" * depth + "}")
    err = cli_error(["evaluate", "--model", str(model_dir), "--world", "e1", "--quick"], capsys)
    assert "model.json" in err and "nested" in err
