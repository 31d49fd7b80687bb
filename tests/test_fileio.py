"""Atomic writes: temporaries named after their writer, stale ones removed, errors naming the
user's path."""

from __future__ import annotations

import errno
import os
import signal
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

from rcnav import fileio
from rcnav.cli import main
from rcnav.fileio import atomic_write_bytes, load_bundle, save_bundle

SRC = str(Path(__file__).resolve().parents[1] / "src")
ARRAYS = {"a": np.arange(6.0).reshape(2, 3)}


def _dead_pid() -> int:
    proc = subprocess.Popen([sys.executable, "-c", "pass"])
    proc.wait()
    return proc.pid


def test_temporary_names_carry_the_writers_pid(tmp_path, monkeypatch):
    seen = []

    def boom(path, **arrays):
        seen.append(Path(path).name)
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(np, "savez_compressed", boom)
    with pytest.raises(OSError):
        save_bundle(tmp_path / "m.npz", "k", 1, ARRAYS, {})
    assert seen and seen[0].startswith(f".m.npz.rcnav-{os.getpid()}.")
    assert seen[0].endswith(".tmp.npz")
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("write", ["bundle", "bytes"])
def test_stale_temporaries_of_dead_writers_are_removed(tmp_path, write):
    dead = _dead_pid()
    live = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(60)"])
    try:
        names = {
            f".m.npz.rcnav-{dead}.abc123_x.tmp.npz": False,  # False: removed
            f".m.json.rcnav-{dead}.q1w2e3r4.tmp": False,
            f".other.png.rcnav-{dead}.zzzzzzzz.tmp": False,
            f".m.npz.rcnav-{live.pid}.abc123_x.tmp.npz": True,  # its writer is still writing
            f".m.npz.rcnav-{os.getpid()}.abc123_x.tmp.npz": True,
            f".m.npz.{dead}.abc123_x.tmp.npz": True,  # not rcnav's naming
            "notes.tmp": True,
        }
        for name in names:
            (tmp_path / name).write_bytes(b"half written")
        if write == "bundle":
            save_bundle(tmp_path / "m.npz", "k", 1, ARRAYS, {})
        else:
            atomic_write_bytes(tmp_path / "r.md", b"report")
        left = {p.name for p in tmp_path.iterdir()}
        assert {n for n, keep in names.items() if keep} <= left
        assert not {n for n, keep in names.items() if not keep} & left
    finally:
        live.kill()
        live.wait()


def test_a_write_killed_half_way_leaves_a_temporary_the_next_write_removes(tmp_path):
    """SIGKILL during a save leaves rcnav's temporary; the next save beside it removes it."""
    script = textwrap.dedent(
        f"""
        import sys, time
        import numpy as np
        from rcnav.fileio import save_bundle
        real = np.savez_compressed
        def slow(path, **arrays):
            real(path, **arrays)
            print("writing", flush=True)
            time.sleep(60)
        np.savez_compressed = slow
        save_bundle({str(tmp_path / "big.npz")!r}, "k", 1, {{"a": np.zeros(1000)}}, {{}})
        """
    )
    env = {**os.environ, "PYTHONPATH": SRC}
    proc = subprocess.Popen([sys.executable, "-c", script], stdout=subprocess.PIPE, env=env)
    try:
        assert proc.stdout.readline().strip() == b"writing"
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait(timeout=10)
    finally:
        proc.kill()
        proc.wait()
    stale = [p.name for p in tmp_path.iterdir()]
    assert len(stale) == 1 and f"rcnav-{proc.pid}." in stale[0], stale
    save_bundle(tmp_path / "big.npz", "k", 1, ARRAYS, {})
    assert sorted(p.name for p in tmp_path.iterdir()) == ["big.json", "big.npz"]
    arrays, _ = load_bundle(tmp_path / "big.npz", "k", 1)
    np.testing.assert_array_equal(arrays["a"], ARRAYS["a"])


@pytest.mark.parametrize("blocked", ["x.npz", "x.json"])
def test_write_errors_name_the_users_path(tmp_path, blocked):
    (tmp_path / blocked).mkdir()  # a directory where the file is to go
    (tmp_path / blocked / "keep").write_text("")
    with pytest.raises(OSError) as info:
        save_bundle(tmp_path / "x", "k", 1, ARRAYS, {})
    assert info.value.filename == str(tmp_path / "x.npz")
    assert ".tmp" not in str(info.value)
    assert not [p.name for p in tmp_path.iterdir() if p.name.startswith(".")]


def test_write_error_through_the_cli_names_out(tmp_path, capsys):
    target = tmp_path / "d.npz"
    target.mkdir()
    (target / "keep").write_text("")
    code = main(
        ["generate", "--world", "e1", "--samples", "8", "--robots", "2"]
        + ["--out", str(tmp_path / "d"), "--quiet"]
    )
    err = capsys.readouterr().err
    assert code == 2
    assert err.startswith(f"rcnav: error: {target}: ") and err.count("\n") == 1, err
    assert ".tmp" not in err
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".")]


def test_remove_stale_temporaries_reports_what_it_removed(tmp_path):
    dead = _dead_pid()
    name = f".a.npz.rcnav-{dead}.abcdefgh.tmp.npz"
    (tmp_path / name).write_bytes(b"")
    assert fileio.remove_stale_temporaries(tmp_path) == [tmp_path / name]
    assert fileio.remove_stale_temporaries(tmp_path / "missing") == []
