"""Generated worlds (`rcnav.env.generate`, `rcnav world generate`): every one loads, its door graph
is connected, its goals are as asked, its rooms differ, its pillars keep clear; seeds repeat."""

from __future__ import annotations

import shlex
import tomllib

import numpy as np
import pytest

from rcnav.cli import main
from rcnav.env.generate import (
    ALIKE_TOL,
    DOOR_WIDTH,
    PILLAR_CLEARANCE,
    SIDE_BOUNDS,
    GenerateParams,
    generate_file,
)
from rcnav.env.robot import RobotParams
from rcnav.env.world import parse_world

#: (rows, cols) -> seeds whose worlds go through the loader (the other checks take 50 of each)
LOADED = {(1, 2): 50, (2, 1): 20, (1, 5): 20, (3, 3): 30, (5, 5): 4, (8, 8): 1}
SEEDS = range(50)


def _world(shape, seed, **kw):
    return generate_file(GenerateParams(*shape, **kw), seed, pillars=False)


def _doc(text: str) -> dict:
    return tomllib.loads(text)


def _body(text: str) -> str:
    """The file without its comment header and name (what the seed draws)."""
    return "\n".join(line for line in text.splitlines() if not line.startswith(("#", "name =")))


def _components(n: int, pairs) -> int:
    """Number of connected groups of rooms 1..n joined by `pairs` (union-find)."""
    parent = list(range(n + 1))

    def root(i):
        while parent[i] != i:
            i = parent[i]
        return i

    for a, b in pairs:
        parent[root(a)] = root(b)
    return len({root(i) for i in range(1, n + 1)})


def _rect(room: dict) -> tuple[float, float, float, float]:
    p = np.array(room["polygon"])
    return p[:, 0].min(), p[:, 1].min(), p[:, 0].max(), p[:, 1].max()


def _profile(rect, centres) -> list[tuple[float, list[float]]]:
    """A room's boundary counter-clockwise from the lower-left corner: per side, its length and
    the distances of its doorway centres from the side's start."""
    x0, y0, x1, y1 = rect
    sides = [
        (x1 - x0, lambda c: c[1] == y0, lambda c: c[0] - x0),
        (y1 - y0, lambda c: c[0] == x1, lambda c: c[1] - y0),
        (x1 - x0, lambda c: c[1] == y1, lambda c: x1 - c[0]),
        (y1 - y0, lambda c: c[0] == x0, lambda c: y1 - c[1]),
    ]
    return [(n, sorted(at(c) for c in centres if on(c))) for n, on, at in sides]


def _same(p, q) -> bool:
    for (n, a), (m, b) in zip(p, q, strict=True):
        if abs(n - m) > ALIKE_TOL or len(a) != len(b):
            return False
        if any(abs(u - v) > ALIKE_TOL for u, v in zip(a, b, strict=True)):
            return False
    return True


def _alike(p, q) -> bool:
    """Whether boundary profiles p and q match after a rotation or a mirror (cyclic shifts of
    the sides, or their order reversed with each side walked backwards)."""
    mirror = [(n, sorted(n - d for d in ds)) for n, ds in reversed(p)]
    return any(_same(v[k:] + v[:k], q) for v in (p, mirror) for k in range(4))


@pytest.mark.parametrize("shape", list(LOADED), ids=lambda s: f"{s[0]}x{s[1]}")
def test_generated_worlds_load_and_connect(shape):
    rows, cols = shape
    n = rows * cols
    for seed in range(LOADED[shape]):
        gen, text = _world(shape, seed)
        world = parse_world(text, f"seed {seed}")  # every check of `rcnav world check`
        doc = _doc(text)
        assert world.n_rooms == n and [r["id"] for r in doc["rooms"]] == list(range(1, n + 1))
        pairs = [tuple(d["rooms"]) for d in doc["doors"]]
        assert _components(n, pairs) == 1
        for a, b in pairs:  # doors join grid neighbours only
            (ra, ca), (rb, cb) = divmod(a - 1, cols), divmod(b - 1, cols)
            assert abs(ra - rb) + abs(ca - cb) == 1
        assert world.goal_rooms.tolist() == sorted({1, cols, n - cols + 1, n})


def _grid_lines(doc: dict) -> dict:
    """Each inner grid line ('x' or 'y', coordinate) -> (its length, wall length on it)."""
    w, h = doc["size"]
    lines: dict = {}
    for wall in doc["walls"]:
        (xa, ya), (xb, yb) = wall["points"]
        assert len(wall["points"]) == 2 and (xa == xb or ya == yb)
        key, length = (("x", xa), h) if xa == xb else (("y", ya), w)
        total = lines.get(key, (length, 0.0))[1]
        lines[key] = (length, total + abs(xb - xa) + abs(yb - ya))
    return lines


@pytest.mark.parametrize("shape", [(1, 2), (3, 3), (5, 5), (8, 8)], ids=lambda s: f"{s[0]}x{s[1]}")
def test_walls_doorways_and_rooms(shape):
    rows, cols = shape
    seeds = SEEDS if rows < 8 else range(5)
    offsets_all, centred = [], []
    for seed in seeds:
        gen, text = _world(shape, seed)
        doc = _doc(text)
        lines = _grid_lines(doc)
        assert len(lines) == rows - 1 + cols - 1
        rects = {r["id"]: _rect(r) for r in doc["rooms"]}
        sides = np.array([[x1 - x0, y1 - y0] for x0, y0, x1, y1 in rects.values()])
        assert sides.min() >= SIDE_BOUNDS[0] and sides.max() <= SIDE_BOUNDS[1]
        offsets = []
        for d in doc["doors"]:
            a, b = (rects[i] for i in d["rooms"])
            cx, cy = d["center"]
            if a[2] == b[0]:  # side by side: on the line x = a's right edge
                key, lo, hi, at = ("x", cx), a[1], a[3], cy
            else:
                key, lo, hi, at = ("y", cy), a[0], a[2], cx
            assert key in lines
            # the doorway's edges clear both ends of its wall by the robot's size at least
            assert at - DOOR_WIDTH / 2 >= lo + 2 * RobotParams().radius
            assert at + DOOR_WIDTH / 2 <= hi - 2 * RobotParams().radius
            offsets.append(min(at - lo, hi - at))
            centred.append(abs(at - (lo + hi) / 2) < 1)
        # each line is wall but for one doorway's width a door on it
        for key, (length, walls) in lines.items():
            on = sum(1 for d in doc["doors"] if d["center"][0 if key[0] == "x" else 1] == key[1])
            assert walls == pytest.approx(length - DOOR_WIDTH * on)
        if len(offsets) > 1:
            assert len(set(offsets)) > 1, f"seed {seed}: every doorway at the same place"
        offsets_all += offsets
        # no two rooms alike (a rotation or mirror of one another within ALIKE_TOL)
        prof = {
            i: _profile(r, [d["center"] for d in doc["doors"] if i in d["rooms"]])
            for i, r in rects.items()
        }
        ids = sorted(prof)
        for k, i in enumerate(ids):
            for j in ids[k + 1 :]:
                assert not _alike(prof[i], prof[j]), f"seed {seed}: rooms {i} and {j} alike"
    # doorways anywhere along their walls, seldom in the middle (that makes mirror images)
    assert np.mean(centred) < 0.2 and len(set(offsets_all)) > min(10, len(offsets_all) // 2)


def test_the_profile_check_finds_alike_rooms():
    """The independent check above is able to fail: e2-symmetric's rooms 7 and 9 are mirror
    images, and a rotated copy of a room is alike."""
    from rcnav.env.world import builtin_world_path

    doc = _doc(builtin_world_path("e2-symmetric").read_text())
    rects = {r["id"]: _rect(r) for r in doc["rooms"]}
    prof = {
        i: _profile(r, [d["center"] for d in doc["doors"] if i in d["rooms"]])
        for i, r in rects.items()
    }
    assert _alike(prof[7], prof[9])
    assert not _alike(prof[5], prof[7])
    p = prof[2]
    assert _alike(p, p[1:] + p[:1]) and not _alike(p, [(s + 10, d) for s, d in p])


def test_goals_as_asked():
    drawn = set()
    for seed in range(20):
        gen, text = _world((4, 5), seed, goals=6)
        goals = [r["id"] for r in _doc(text)["rooms"] if r.get("goal")]
        assert len(goals) == 6 and set(goals) <= set(range(1, 21))
        assert tuple(goals) == gen.goals
        drawn.add(tuple(goals))
    assert len(drawn) > 10  # drawn by the seed
    _, text = _world((3, 2), 0, goals="all")
    assert all(r.get("goal") for r in _doc(text)["rooms"])
    for shape, corners in (((1, 2), [1, 2]), ((1, 5), [1, 5]), ((4, 1), [1, 4]), ((2, 3), None)):
        _, text = _world(shape, 1)
        expected = corners or [1, 3, 4, 6]
        assert [r["id"] for r in _doc(text)["rooms"] if r.get("goal")] == expected


def test_same_seed_same_file_other_seeds_other_worlds():
    for shape in ((1, 2), (3, 3), (5, 5)):
        texts = [_world(shape, s)[1] for s in SEEDS]
        assert texts[7] == _world(shape, 7)[1]
        assert len({_body(t) for t in texts}) == len(texts)


def test_size_is_kept_and_rooms_still_vary():
    widths = set()
    for seed in range(20):
        gen, text = _world((3, 4), seed, size=(430.0, 300.0))
        doc = _doc(text)
        assert doc["size"] == [430.0, 300.0]
        xs = sorted({p[0] for r in doc["rooms"] for p in r["polygon"]})
        ys = sorted({p[1] for r in doc["rooms"] for p in r["polygon"]})
        assert xs[0] == 0 and xs[-1] == 430 and ys[0] == 0 and ys[-1] == 300
        w, h = np.diff(xs), np.diff(ys)
        assert len(w) == 4 and len(h) == 3
        assert min(w.min(), h.min()) >= SIDE_BOUNDS[0] and max(w.max(), h.max()) <= SIDE_BOUNDS[1]
        widths.add(tuple(w))
    assert len(widths) == 20


@pytest.mark.parametrize("shape,k,seeds", [((3, 3), 6, 10), ((5, 5), 20, 3), ((1, 2), 2, 10)])
def test_pillars_clear_of_walls_doorways_and_each_other(shape, k, seeds):
    assert PILLAR_CLEARANCE >= 2 * RobotParams().radius + 2  # the robot passes beside one
    for seed in range(seeds):
        params = GenerateParams(*shape, pillars=k)
        gen, text = generate_file(params, seed)
        _, bare = generate_file(params, seed, pillars=False)
        world = parse_world(bare)
        obstacles = _doc(text)["obstacles"]
        assert text.startswith(bare) and len(obstacles) == k
        # the pillars leave the rest of the world as it is without them
        assert _body(bare) == _body(_world(shape, seed)[1])
        centres = np.array([o["center"] for o in obstacles], dtype=float)
        radii = np.array([o["radius"] for o in obstacles], dtype=float)
        for o in obstacles:
            assert set(o) == {"shape", "center", "radius"} and o["shape"] == "disc"
        assert np.all((radii >= 2) & (radii <= 10))
        assert [p.center for p in gen.pillars] == [tuple(c) for c in centres.tolist()]
        segs = world.segments
        doors = np.array([d.center for d in world.doors])
        for c, r in zip(centres, radii, strict=True):
            room = int(world.locate(c[None])[0])
            assert room > 0
            x0, y0, x1, y1 = _rect({"polygon": world.room(room).polygon})
            assert min(c[0] - x0, x1 - c[0], c[1] - y0, y1 - c[1]) >= r + PILLAR_CLEARANCE
            a, b = segs[:, :2], segs[:, 2:]
            t = np.clip(((c - a) * (b - a)).sum(1) / ((b - a) ** 2).sum(1), 0, 1)
            wall = np.hypot(*(a + t[:, None] * (b - a) - c).T).min()
            assert wall >= r + PILLAR_CLEARANCE
            assert np.hypot(*(doors - c).T).min() >= r + DOOR_WIDTH / 2 + PILLAR_CLEARANCE
        gap = np.hypot(*(centres[:, None] - centres[None]).transpose(2, 0, 1))
        need = radii[:, None] + radii[None] + PILLAR_CLEARANCE
        assert np.all((gap >= need) | np.eye(k, dtype=bool))


def test_cli_writes_a_world_that_checks_and_its_header_repeats_it(tmp_path, capsys):
    out = tmp_path / "gen.toml"
    assert main(["world", "generate", "--seed", "5", "--rooms", "2x3", "--out", str(out)]) == 0
    assert str(out) in capsys.readouterr().out
    text = out.read_text()
    assert text == generate_file(GenerateParams(2, 3), 5)[1]
    assert main(["world", "check", str(out)]) == 0
    assert "'gen-2x3-seed5'" in capsys.readouterr().out
    first = text.splitlines()[0]
    assert "--seed 5" in first and "--rooms 2x3" in first
    command = shlex.split(first.split("`")[1])
    assert command[:3] == ["rcnav", "world", "generate"]
    again = tmp_path / "again.toml"
    assert main([*command[1:], "--out", str(again)]) == 0
    assert again.read_bytes() == out.read_bytes()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["again.toml", "gen.toml"]


@pytest.mark.parametrize(
    "args,says",
    [
        (["--rooms", "3y3"], "--rooms"),
        (["--rooms", "3x"], "--rooms"),
        (["--rooms", "0x4"], "--rooms"),
        (["--rooms", "1x1"], "--rooms 1x1"),
        (["--rooms", "13x3"], "--rooms 13x3"),
        (["--rooms", "3x3", "--size", "100x300"], "--size 100x300"),
        (["--rooms", "3x3", "--size", "300xfoo"], "--size"),
        (["--rooms", "3x3", "--size", "-300x300"], "--size"),
        (["--rooms", "3x3", "--goals", "1"], "--goals"),
        (["--rooms", "3x3", "--goals", "10"], "--goals 10"),
        (["--rooms", "3x3", "--goals", "middle"], "--goals"),
        (["--rooms", "2x2", "--pillars", "100"], "--pillars 100"),
        (["--rooms", "3x3", "--pillars", "-1"], "--pillars"),
    ],
)
def test_cli_bad_options_exit_2_with_one_line_and_no_file(tmp_path, capsys, args, says):
    out = tmp_path / "w.toml"
    code = None
    try:
        code = main(["world", "generate", "--seed", "1", *args, "--out", str(out)])
    except SystemExit as e:  # argparse's own errors
        code = e.code
    assert code == 2
    captured = capsys.readouterr()
    err = captured.err.strip()
    assert captured.out == "" and says in err and len(err.splitlines()) == 1
    assert "Traceback" not in err
    assert list(tmp_path.iterdir()) == []


def test_cli_bad_out_exit_2_with_one_line_and_no_file(tmp_path, capsys):
    (tmp_path / "folder.toml").mkdir()
    (tmp_path / "file").write_text("")
    for out in ("w.txt", "folder.toml", "file/w.toml"):
        code = main(["world", "generate", "--seed", "1", "--rooms", "2x2", "--out",
                     str(tmp_path / out)])  # fmt: skip
        assert code == 2
        err = capsys.readouterr().err.strip()
        assert "--out" in err and len(err.splitlines()) == 1
    assert sorted(p.name for p in tmp_path.iterdir()) == ["file", "folder.toml"]
    assert list((tmp_path / "folder.toml").iterdir()) == []


@pytest.mark.parametrize("seed", range(6))
def test_a_world_with_pillars_loads_with_them_as_static_obstacles(seed):
    params = GenerateParams(3, 3, pillars=4)
    gen, text = generate_file(params, seed)
    world = parse_world(text)
    assert len(world.obstacles) == 4
    for o, p in zip(world.obstacles, _doc(text)["obstacles"], strict=True):
        assert np.allclose(o.center, p["center"]) and o.radius == p["radius"]
