"""CLI: `rcnav generate` and `rcnav dataset show` (exit codes, files written, errors)."""

from __future__ import annotations

import json

import numpy as np
import pytest

from rcnav.cli import main
from rcnav.fileio import save_bundle
from rcnav.teacher.recording import DATASET_KIND, DATASET_VERSION, load_dataset

PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"


def generate(out, seed=3, *extra) -> int:
    argv = [
        "generate",
        "--world",
        "e1",
        "--samples",
        "2000",
        "--robots",
        "4",
        "--seed",
        str(seed),
        "--out",
        str(out),
        "--quiet",
        *extra,
    ]
    return main(argv)


@pytest.fixture(scope="module")
def generated(tmp_path_factory):
    d = tmp_path_factory.mktemp("gen")
    assert generate(d / "d.npz") == 0
    return d / "d.npz"


def test_generate_writes_a_loadable_pair(generated, e1, capsys):
    assert sorted(p.name for p in generated.parent.iterdir()) == ["d.json", "d.npz"]
    data = load_dataset(generated, world=e1)
    assert (data.n_sequences, data.n_steps) == (4, 500)
    assert data.meta["seed"] == 3 and data.meta["perturb"] is True
    assert data.perturbed.any()
    side = json.loads(generated.with_suffix(".json").read_text())
    assert side["kind"] == DATASET_KIND and side["world"]["name"] == e1.name


def test_generate_same_seed_same_arrays(tmp_path, generated, capsys):
    assert generate(tmp_path / "again.npz") == 0
    assert "again.npz" in capsys.readouterr().out
    a, b = load_dataset(generated), load_dataset(tmp_path / "again.npz")
    for k, v in a.arrays().items():
        assert np.array_equal(v, getattr(b, k)), k
    assert generate(tmp_path / "other.npz", 4) == 0
    assert not np.array_equal(a.pose, load_dataset(tmp_path / "other.npz").pose)


def test_generate_no_perturb(tmp_path):
    assert generate(tmp_path / "np.npz", 3, "--no-perturb") == 0
    data = load_dataset(tmp_path / "np.npz")
    assert not data.perturbed.any() and np.array_equal(data.command, data.executed)


def test_dataset_show_writes_png(tmp_path, generated, capsys):
    out = tmp_path / "show.png"
    assert main(["dataset", "show", str(generated), "--out", str(out), "--steps", "300"]) == 0
    assert out.read_bytes()[:8] == PNG_SIGNATURE
    assert sorted(p.name for p in tmp_path.iterdir()) == ["show.png"]


def test_generate_bad_world(tmp_path, capsys):
    rc = main(
        [
            "generate",
            "--world",
            "no-such-world",
            "--samples",
            "100",
            "--out",
            str(tmp_path / "x.npz"),
            "--quiet",
        ]
    )
    assert rc == 2
    err = capsys.readouterr().err
    assert "rcnav: error" in err and "no-such-world" in err
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("bad", ["0", "-3", "many"])
def test_generate_bad_numbers(tmp_path, capsys, bad):
    with pytest.raises(SystemExit) as e:
        main(["generate", "--world", "e1", "--samples", bad, "--out", str(tmp_path / "x.npz")])
    assert e.value.code == 2
    assert "--samples" in capsys.readouterr().err
    assert list(tmp_path.iterdir()) == []


def _copy_pair(src, dst_dir, name="c"):
    dst = dst_dir / f"{name}.npz"
    dst.write_bytes(src.read_bytes())
    dst.with_suffix(".json").write_bytes(src.with_suffix(".json").read_bytes())
    return dst


@pytest.mark.parametrize("damage", ["truncate", "flip", "no-sidecar", "bad-json"])
def test_dataset_show_corrupt(tmp_path, generated, capsys, damage):
    path = _copy_pair(generated, tmp_path)
    raw = path.read_bytes()
    if damage == "truncate":
        path.write_bytes(raw[: len(raw) // 3])
    elif damage == "flip":
        b = bytearray(raw)
        b[len(b) // 2] ^= 0xFF
        path.write_bytes(bytes(b))
    elif damage == "no-sidecar":
        path.with_suffix(".json").unlink()
    else:
        path.with_suffix(".json").write_text("{not json")
    out = tmp_path / "show.png"
    assert main(["dataset", "show", str(path), "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert "rcnav: error" in err and "c." in err
    assert not out.exists()
    assert not any(p.suffix == ".png" or p.name.endswith(".tmp") for p in tmp_path.iterdir())


def test_dataset_show_wrong_world(tmp_path, generated, capsys):
    out = tmp_path / "show.png"
    assert main(["dataset", "show", str(generated), "--out", str(out), "--world", "e2"]) == 2
    assert "world.sha256" in capsys.readouterr().err
    assert not out.exists()


def test_dataset_show_sidecar_without_world(tmp_path, generated, capsys):
    data = load_dataset(generated)
    meta = {
        k: v
        for k, v in data.meta.items()
        if k not in ("world", "kind", "format_version", "npz_sha256")
    }
    path = tmp_path / "nw.npz"
    save_bundle(path, DATASET_KIND, DATASET_VERSION, data.arrays(), meta)
    out = tmp_path / "show.png"
    assert main(["dataset", "show", str(path), "--out", str(out)]) == 2
    assert not out.exists()


@pytest.mark.parametrize("command", ["generate", "reproduce", "evaluate", "drive"])
def test_negative_seed_is_a_usage_error(command, capsys):
    argv = {
        "generate": ["generate", "--world", "e1", "--out", "x.npz"],
        "reproduce": ["reproduce", "--out", "never-made"],
        "evaluate": ["evaluate", "--model", "m", "--world", "e1"],
        "drive": ["drive", "--model", "m", "--world", "e1", "--start", "1", "--goal", "2"],
    }[command]
    with pytest.raises(SystemExit) as e:
        main([*argv, "--seed", "-1"])
    assert e.value.code == 2
    assert "--seed: expected an integer >= 0, got '-1'" in capsys.readouterr().err


def test_generate_output_names(tmp_path, capsys):
    """Any suffix but .npz is kept and .npz appended (a name with a dot in it is not cut
    short, so runs named e1.seed1 and e1.seed2 do not overwrite each other); a folder is refused."""
    assert generate(tmp_path / "e1.seed1") == 0
    assert generate(tmp_path / "e1.seed2") == 0
    names = sorted(p.name for p in tmp_path.iterdir())
    assert names == ["e1.seed1.json", "e1.seed1.npz", "e1.seed2.json", "e1.seed2.npz"]
    load_dataset(tmp_path / "e1.seed1")  # loads by the same name
    capsys.readouterr()
    (tmp_path / "dir").mkdir()
    assert generate(tmp_path / "dir") == 2
    assert "is a directory" in capsys.readouterr().err
    assert not (tmp_path / "dir.npz").exists()
