"""`rcnav world check` and `rcnav world show`."""

from __future__ import annotations

import struct
import subprocess
import sys

import pytest

from rcnav.cli import main
from rcnav.env.world import builtin_world_path

PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"


@pytest.mark.parametrize("name,n_rooms", [("e1", 4), ("e2", 9)])
def test_world_check_builtin(name, n_rooms, capsys):
    assert main(["world", "check", name]) == 0
    out, err = capsys.readouterr()
    assert f"'{name}'" in out
    assert f"{n_rooms} rooms" in out
    assert err == ""


def test_world_check_file(tmp_path, capsys):
    path = tmp_path / "mine.toml"
    path.write_text(builtin_world_path("e2").read_text().replace('name = "e2"', 'name = "mine"'))
    assert main(["world", "check", str(path)]) == 0
    out, _ = capsys.readouterr()
    assert "'mine'" in out and str(path) in out


def test_world_check_bad_file(tmp_path, capsys):
    text = builtin_world_path("e1").read_text()
    old = "[[55.0, 45.0], [110.0, 45.0], [110.0, 100.0], [55.0, 100.0]]"
    assert old in text
    bad = tmp_path / "broken.toml"
    bad.write_text(text.replace(old, old[:-1] + ", [80.0, 30.0]]"))
    assert main(["world", "check", str(bad)]) == 2
    out, err = capsys.readouterr()
    assert out == ""
    assert str(bad) in err
    assert "rooms[1].polygon" in err and "self-intersecting" in err
    assert "Traceback" not in err


def test_world_check_missing_file(tmp_path, capsys):
    missing = tmp_path / "nope.toml"
    assert main(["world", "check", str(missing)]) == 2
    _, err = capsys.readouterr()
    assert str(missing) in err


def test_world_check_bad_toml(tmp_path, capsys):
    bad = tmp_path / "syntax.toml"
    bad.write_text('name = "x\nsize = [1, 2]\n')
    assert main(["world", "check", str(bad)]) == 2
    _, err = capsys.readouterr()
    assert str(bad) in err and "TOML" in err


def test_world_show_writes_png(tmp_path, capsys):
    out_dir = tmp_path / "tmp"
    out_dir.mkdir()
    target = out_dir / "x.png"
    assert main(["world", "show", "e2", "--out", str(target)]) == 0
    data = target.read_bytes()
    assert data[:8] == PNG_SIGNATURE
    length, kind = struct.unpack(">I4s", data[8:16])
    assert kind == b"IHDR" and length == 13
    width, height = struct.unpack(">II", data[16:24])
    assert width > 100 and height > 100
    assert data[-8:-4] == b"IEND"
    assert sorted(p.name for p in out_dir.iterdir()) == ["x.png"]  # no temp files left
    assert str(target) in capsys.readouterr().out


def test_world_show_bad_world_writes_nothing(tmp_path, capsys):
    bad = tmp_path / "bad.toml"
    bad.write_text(builtin_world_path("e1").read_text().replace("id = 3", "id = 2"))
    target = tmp_path / "y.png"
    assert main(["world", "show", str(bad), "--out", str(target)]) == 2
    assert not target.exists()
    _, err = capsys.readouterr()
    assert str(bad) in err and "rooms[2].id" in err


def test_cli_process_exit_code(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text(builtin_world_path("e1").read_text().replace("rooms = [3, 4]", "rooms = [3, 9]"))
    proc = subprocess.run(
        [sys.executable, "-m", "rcnav.cli", "world", "check", str(bad)],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert proc.returncode == 2
    assert str(bad) in proc.stderr and "doors[2].rooms" in proc.stderr


def test_world_show_writes_the_format_its_suffix_names(tmp_path, capsys):
    assert main(["world", "show", "e1", "--out", str(tmp_path / "w.pdf")]) == 0
    assert (tmp_path / "w.pdf").read_bytes().startswith(b"%PDF")
    assert main(["world", "show", "e1", "--out", str(tmp_path / "w")]) == 0
    assert (tmp_path / "w.png").read_bytes().startswith(PNG_SIGNATURE)
    capsys.readouterr()
    for bad, fragment in (("w.xyz", "not '.xyz'"), (".", "is a directory")):
        assert main(["world", "show", "e1", "--out", str(tmp_path / bad)]) == 2
        err = capsys.readouterr().err
        assert err.startswith("rcnav: error: ") and fragment in err and "Traceback" not in err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["w.pdf", "w.png"]


def test_an_output_path_that_cannot_be_written_is_a_one_line_error(tmp_path, capsys):
    (tmp_path / "afile").write_text("")
    assert main(["world", "show", "e1", "--out", str(tmp_path / "afile" / "w.png")]) == 2
    err = capsys.readouterr().err
    assert err.startswith("rcnav: error: ") and "afile" in err and len(err.splitlines()) == 1


@pytest.mark.parametrize(
    "argv",
    [
        ["world", "check", "{w}"],
        ["drive", "--world", "{w}", "--model", "m", "--start", "1", "--goal", "2", "--out", "x"],
        ["evaluate", "--world", "{w}", "--model", "m"],
    ],
    ids=["world check", "drive", "evaluate"],
)
def test_deeply_nested_world_exits_2_with_one_line(tmp_path, capsys, argv):
    text = builtin_world_path("e1").read_text()
    deep = tmp_path / "deep.toml"
    deep.write_text(text.replace("size = [165.0, 150.0]", "size = " + "[" * 5000 + "]" * 5000))
    assert main([a.replace("{w}", str(deep)) for a in argv]) == 2
    _, err = capsys.readouterr()
    assert err == f"rcnav: error: {deep}: bad TOML: arrays or tables nested too deeply\n"


def test_world_with_a_byte_order_mark_checks(tmp_path, capsys):
    bom = tmp_path / "bom.toml"
    bom.write_bytes(b"\xef\xbb\xbf" + builtin_world_path("e1").read_bytes())
    assert main(["world", "check", str(bom)]) == 0
    assert "4 rooms" in capsys.readouterr().out
