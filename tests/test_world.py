"""World files: validation messages, the built-in worlds E1 and E2, routes, room location."""

from __future__ import annotations

import itertools

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st
from independent import bfs_hops, door_graph, seg_dist, wall_segments
from matplotlib.path import Path as MplPath

from rcnav.env.world import load_world, parse_world
from rcnav.errors import WorldError

SRC = "broken/world.toml"


# --------------------------------------------------------------------------- independent helpers


def edges_of(poly: np.ndarray) -> np.ndarray:
    return np.hstack([poly, np.roll(poly, -1, axis=0)])


def doorway_width(world, door) -> float:
    """Free length of the shared room boundary line through a door centre, between wall hits."""
    c = np.array(door.center)
    poly = world.room(door.rooms[0]).polygon
    e = edges_of(poly)
    k = int(np.argmin(seg_dist(c, e)[0]))
    u = e[k, 2:] - e[k, :2]
    u = u / np.linalg.norm(u)

    def cross(a, b):
        return a[0] * b[1] - a[1] * b[0]

    lo, hi = -np.inf, np.inf
    for s in wall_segments(world):
        p, q = s[:2], s[2:]
        d = q - p
        den = cross(u, d)
        if abs(den) < 1e-12:
            if abs(cross(p - c, u)) > 1e-9:
                continue  # parallel, off the line
            ss = sorted([float(np.dot(p - c, u)), float(np.dot(q - c, u))])
            if ss[0] <= 0 <= ss[1]:
                return 0.0
            if ss[1] < 0:
                lo = max(lo, ss[1])
            else:
                hi = min(hi, ss[0])
            continue
        t = cross(c - p, u) / cross(d, u)
        if -1e-12 <= t <= 1 + 1e-12:
            s_hit = cross(p - c, d) / den
            if abs(s_hit) < 1e-12:
                return 0.0
            if s_hit < 0:
                lo = max(lo, s_hit)
            else:
                hi = min(hi, s_hit)
    return hi - lo


def mutate(text: str, old: str, new: str, count: int = 1) -> str:
    assert text.count(old) >= 1, f"test setup: {old!r} not in the world text"
    return text.replace(old, new, count)


def drop_last_door(text: str) -> str:
    head, sep, _ = text.rpartition("[[doors]]")
    assert sep
    return head


# --------------------------------------------------------------------------- validation


E1_CASES = [
    # (case id, transform of the e1 text, field, message fragment)
    ("unknown-top-key", lambda t: 'colour = "red"\n' + t, "colour", "unknown key"),
    (
        "unknown-room-key",  # a typo that would make room 1 no goal room, silently
        lambda t: mutate(t, "goal = true", "goals = true"),
        "rooms[0].goals",
        "unknown key",
    ),
    (
        "second-door-same-rooms",
        lambda t: t + "[[doors]]\nrooms = [4, 1]\ncenter = [27.5, 45.0]\n",
        "doors[3].rooms",
        "a second door between rooms [4, 1]",
    ),
    (
        "room-id-huge",
        lambda t: mutate(t, "id = 1\n", "id = 100000000000\n"),
        "rooms[0].id",
        "at most",
    ),
    ("size-huge", lambda t: mutate(t, "size = [165.0,", "size = [1e7,"), "size", "at most"),
    (
        "wall-cuts-a-room-in-two",
        lambda t: t + "[[walls]]\npoints = [[0.0, 100.0], [55.0, 100.0]]\n",
        "walls",
        "walls cut room 1 into 2 parts",
    ),
    (
        "rooms-open-with-no-door",
        lambda t: mutate(
            t,
            "[[110.0, 45.0], [110.0, 100.0], [55.0, 100.0]]",
            "[[110.0, 100.0], [55.0, 100.0]]",
        ),
        "walls",
        "rooms 2 and 3 open onto each other",
    ),
    ("bad-toml", lambda t: mutate(t, 'name = "e1"', 'name = "e1'), None, "TOML"),
    ("bad-toml-table", lambda t: mutate(t, "[[rooms]]", "[[rooms]"), None, "TOML"),
    ("missing-name", lambda t: mutate(t, 'name = "e1"\n', ""), "name", "non-empty string"),
    ("name-not-string", lambda t: mutate(t, 'name = "e1"', "name = 3"), "name", "string"),
    ("name-empty", lambda t: mutate(t, 'name = "e1"', 'name = ""'), "name", "non-empty"),
    ("missing-size", lambda t: mutate(t, "size = [165.0, 150.0]\n", ""), "size", "[width, height]"),
    (
        "size-one-value",
        lambda t: mutate(t, "size = [165.0, 150.0]", "size = [165.0]"),
        "size",
        "[width, height]",
    ),
    (
        "size-not-list",
        lambda t: mutate(t, "size = [165.0, 150.0]", "size = 165.0"),
        "size",
        "[width, height]",
    ),
    (
        "size-string",
        lambda t: mutate(t, "size = [165.0, 150.0]", 'size = ["165", 150.0]'),
        "size[0]",
        "expected a number",
    ),
    (
        "size-zero",
        lambda t: mutate(t, "size = [165.0, 150.0]", "size = [165.0, 0.0]"),
        "size",
        "positive",
    ),
    (
        "size-negative",
        lambda t: mutate(t, "size = [165.0, 150.0]", "size = [-165.0, 150.0]"),
        "size",
        "positive",
    ),
    (
        "door-unknown-room",
        lambda t: mutate(t, "rooms = [3, 4]", "rooms = [3, 7]"),
        "doors[2].rooms",
        "unknown room id 7",
    ),
    (
        "door-same-room",
        lambda t: mutate(t, "rooms = [3, 4]", "rooms = [4, 4]"),
        "doors[2].rooms",
        "two different rooms",
    ),
    (
        "door-one-room",
        lambda t: mutate(t, "rooms = [3, 4]", "rooms = [3]"),
        "doors[2].rooms",
        "two room ids",
    ),
    (
        "door-bool-room",
        lambda t: mutate(t, "rooms = [3, 4]", "rooms = [3, true]"),
        "doors[2].rooms",
        "two room ids",
    ),
    ("duplicate-id", lambda t: mutate(t, "id = 3", "id = 2"), "rooms[2].id", "duplicate room id 2"),
    ("id-zero", lambda t: mutate(t, "id = 3", "id = 0"), "rooms[2].id", "positive integer"),
    ("id-string", lambda t: mutate(t, "id = 3", 'id = "3"'), "rooms[2].id", "positive integer"),
    (
        "door-off-boundary",
        lambda t: mutate(t, "center = [82.5, 45.0]", "center = [82.5, 100.0]"),
        "doors[1].center",
        "not on the boundary of room 4",
    ),
    (
        "door-near-wall",
        lambda t: mutate(t, "center = [27.5, 45.0]", "center = [11.0, 45.0]"),
        "doors[0].center",
        "from a wall",
    ),
    ("door-graph-disconnected", drop_last_door, "doors", "not connected"),
    (
        "one-goal-room",
        lambda t: mutate(t, "goal = true", "goal = false", 2),
        "rooms",
        "at least two goal rooms",
    ),
    (
        "goal-not-bool",
        lambda t: mutate(t, "goal = true", 'goal = "yes"'),
        "rooms[0].goal",
        "true or false",
    ),
    (
        "wall-point-outside",
        lambda t: mutate(t, "[[0.0, 45.0], [7.5, 45.0]]", "[[-1.0, 45.0], [7.5, 45.0]]"),
        "walls[0].points[0]",
        "outside size",
    ),
    (
        "room-point-outside",
        lambda t: mutate(t, "[[0.0, 0.0], [165.0, 0.0]", "[[0.0, 0.0], [170.0, 0.0]"),
        "rooms[3].polygon[1]",
        "outside size",
    ),
    (
        "wall-point-above",
        lambda t: mutate(t, "[[55.0, 45.0], [55.0, 150.0]]", "[[55.0, 45.0], [55.0, 150.5]]"),
        "walls[4].points[1]",
        "outside size",
    ),
    (
        "self-intersecting",
        lambda t: mutate(
            t,
            "[[55.0, 45.0], [110.0, 45.0], [110.0, 100.0], [55.0, 100.0]]",
            "[[55.0, 45.0], [110.0, 45.0], [110.0, 100.0], [55.0, 100.0], [80.0, 30.0]]",
        ),
        "rooms[1].polygon",
        "self-intersecting",
    ),
    (
        "bowtie-polygon",
        lambda t: mutate(
            t,
            "[[55.0, 45.0], [110.0, 45.0], [110.0, 100.0], [55.0, 100.0]]",
            "[[55.0, 45.0], [110.0, 45.0], [55.0, 100.0], [100.0, 90.0]]",
        ),
        "rooms[1].polygon",
        "self-intersecting",
    ),
    (
        "non-numeric-coordinate",
        lambda t: mutate(t, "[[55.0, 45.0], [110.0, 45.0],", '[["55", 45.0], [110.0, 45.0],'),
        "rooms[1].polygon[0]",
        "expected a number",
    ),
    (
        "bool-coordinate",
        lambda t: mutate(t, "[[0.0, 45.0], [7.5, 45.0]]", "[[0.0, 45.0], [12.5, true]]"),
        "walls[0].points[1]",
        "expected a number",
    ),
    (
        "nan-coordinate",
        lambda t: mutate(t, "[[0.0, 45.0], [7.5, 45.0]]", "[[0.0, 45.0], [12.5, nan]]"),
        "walls[0].points[1]",
        "finite",
    ),
    (
        "point-not-pair",
        lambda t: mutate(t, "[[0.0, 45.0], [7.5, 45.0]]", "[[0.0, 45.0], [7.5, 45.0, 1.0]]"),
        "walls[0].points[1]",
        "[x, y]",
    ),
    (
        "wall-one-point",
        lambda t: mutate(t, "[[0.0, 45.0], [7.5, 45.0]]", "[[0.0, 45.0]]"),
        "walls[0].points",
        "at least 2",
    ),
    (
        "wall-zero-length",
        lambda t: mutate(t, "[[0.0, 45.0], [7.5, 45.0]]", "[[0.0, 45.0], [0.0, 45.0]]"),
        "walls[0].points",
        "zero-length",
    ),
    (
        "walls-not-tables",
        lambda t: "walls = 3\n" + t.replace("[[walls]]", "[[wallz]]"),
        "walls",
        "array of tables",
    ),
]

TWO_CASES = [
    (
        "overlap",
        lambda t: mutate(
            t,
            "[[50.0, 0.0], [100.0, 0.0], [100.0, 50.0], [50.0, 50.0]]",
            "[[50.0, 0.0], [100.0, 0.0], [100.0, 50.0], [50.0, 50.0], [50.0, 45.0], [40.0, 45.0], "
            "[40.0, 40.0], [50.0, 40.0]]",
        ),
        "rooms[1].polygon",
        "overlaps room 1",
    ),
    (
        "not-covering",
        lambda t: mutate(
            t,
            "[[50.0, 0.0], [100.0, 0.0], [100.0, 50.0], [50.0, 50.0]]",
            "[[50.0, 0.0], [90.0, 0.0], [90.0, 50.0], [50.0, 50.0]]",
        ),
        "rooms",
        "do not cover the free space",
    ),
    (
        "door-center-inside-room",
        lambda t: mutate(t, "center = [50.0, 25.0]", "center = [25.0, 25.0]"),
        "doors[0].center",
        "not on the boundary of room 1",
    ),
    (
        "door-too-close-to-wall",
        lambda t: mutate(t, "center = [50.0, 25.0]", "center = [50.0, 12.0]"),
        "doors[0].center",
        "from a wall",
    ),
    (
        "one-goal",
        lambda t: (
            t[: t.rindex("goal = true")]
            + "goal = false"
            + t[t.rindex("goal = true") + len("goal = true") :]
        ),
        "rooms",
        "at least two goal rooms",
    ),
    (
        "one-room",
        lambda t: t[: t.index("[[rooms]]\nid = 2")] + t[t.index("[[doors]]") :],
        "rooms",
        "at least 2 rooms",
    ),
    (
        "zero-area",
        lambda t: mutate(
            t,
            "[[50.0, 0.0], [100.0, 0.0], [100.0, 50.0], [50.0, 50.0]]",
            "[[50.0, 0.0], [75.0, 0.0], [100.0, 0.0]]",
        ),
        "rooms[1].polygon",
        "zero area",
    ),
    (
        "door-missing-center",
        lambda t: mutate(t, "center = [50.0, 25.0]\n", ""),
        "doors[0].center[0]",
        "expected [x, y]",
    ),
    (
        "door-center-string",
        lambda t: mutate(t, "center = [50.0, 25.0]", 'center = ["50", 25.0]'),
        "doors[0].center[0]",
        "expected a number",
    ),
    ("no-doors", lambda t: t[: t.index("[[doors]]")], "doors", "not connected"),
    (
        "polygon-too-short",
        lambda t: mutate(
            t,
            "[[50.0, 0.0], [100.0, 0.0], [100.0, 50.0], [50.0, 50.0]]",
            "[[50.0, 0.0], [100.0, 0.0]]",
        ),
        "rooms[1].polygon",
        "at least 3",
    ),
]


def _check_message(err: WorldError, field: str | None, fragment: str) -> None:
    msg = str(err)
    assert msg.startswith(f"{SRC}: "), msg
    if field is not None:
        assert msg.startswith(f"{SRC}: {field}: "), msg
    assert fragment in msg, msg


def test_base_texts_are_valid(e1_text, two_room_text):
    assert parse_world(e1_text, SRC).name == "e1"
    two = parse_world(two_room_text, SRC)
    assert two.n_rooms == 2 and two.source == SRC


@pytest.mark.parametrize("case", E1_CASES, ids=[c[0] for c in E1_CASES])
def test_e1_rejections(case, e1_text):
    _, transform, field, fragment = case
    text = transform(e1_text)
    assert text != e1_text
    with pytest.raises(WorldError) as info:
        parse_world(text, SRC)
    _check_message(info.value, field, fragment)


@pytest.mark.parametrize("case", TWO_CASES, ids=[c[0] for c in TWO_CASES])
def test_two_room_rejections(case, two_room_text):
    _, transform, field, fragment = case
    text = transform(two_room_text)
    assert text != two_room_text
    with pytest.raises(WorldError) as info:
        parse_world(text, SRC)
    _check_message(info.value, field, fragment)


def test_exact_self_intersecting_message(e1_text):
    text = mutate(
        e1_text,
        "[165.0, 150.0], [55.0, 150.0], [55.0, 100.0], [110.0, 100.0]]",
        "[165.0, 150.0], [55.0, 100.0], [55.0, 150.0], [110.0, 100.0]]",
    )
    with pytest.raises(
        WorldError,
        match=r"^broken/world\.toml: rooms\[2\]\.polygon: "
        r"self-intersecting$",
    ):
        parse_world(text, SRC)


def test_load_world_file_errors_name_the_path(tmp_path, e1_text):
    good = tmp_path / "good.toml"
    good.write_text(e1_text)
    w = load_world(good)
    assert w.source == str(good) and w.n_rooms == 4
    assert w.sha256 == load_world("e1").sha256

    bad = tmp_path / "bad.toml"
    bad.write_text(mutate(e1_text, "id = 3", "id = 1"))
    with pytest.raises(WorldError) as info:
        load_world(bad)
    assert str(info.value).startswith(f"{bad}: rooms[2].id: ")

    missing = tmp_path / "nope.toml"
    with pytest.raises(WorldError) as info:
        load_world(missing)
    assert str(info.value).startswith(str(missing))

    binary = tmp_path / "binary.toml"
    binary.write_bytes(b"\xff\xfe\x00garbage")
    with pytest.raises(WorldError) as info:
        load_world(binary)
    assert str(binary) in str(info.value)


# --------------------------------------------------------------------------- built-in worlds


def test_e1_layout(e1):
    assert e1.name == "e1" and e1.source == "e1"
    assert e1.size == (165.0, 150.0)
    assert e1.n_rooms == 4
    assert sorted(e1.room_ids.tolist()) == [1, 2, 3, 4]
    assert sorted(e1.goal_rooms.tolist()) == [1, 2, 3]
    assert not e1.room(4).goal
    for g in (1, 2, 3):
        doors = [d for d in e1.doors if g in d.rooms]
        assert len(doors) == 1
        assert set(doors[0].rooms) == {g, 4}
    assert len(e1.doors) == 3
    # rooms tile the box: areas add up to the box area
    area = sum(_area(r.polygon) for r in e1.rooms)
    assert area == pytest.approx(165.0 * 150.0)


def _area(poly: np.ndarray) -> float:
    x, y = poly[:, 0], poly[:, 1]
    return 0.5 * abs(
        sum(x[i] * y[(i + 1) % len(x)] - x[(i + 1) % len(x)] * y[i] for i in range(len(x)))
    )


@pytest.mark.parametrize("name", ["e2", "e2-symmetric"])
def test_e2_layout(name):
    e2 = load_world(name)
    assert e2.name == name
    assert e2.size == (300.0, 300.0)
    assert e2.n_rooms == 9
    for k in range(1, 10):
        row, col = divmod(k - 1, 3)
        x0, y1 = 100.0 * col, 300.0 - 100.0 * row
        poly = e2.room(k).polygon
        np.testing.assert_allclose(poly.min(0), [x0, y1 - 100.0])
        np.testing.assert_allclose(poly.max(0), [x0 + 100.0, y1])
        assert _area(poly) == pytest.approx(100.0 * 100.0)
        assert e2.locate(np.array([x0 + 50.0, y1 - 50.0])) == k
    assert e2.locate(np.array([50.0, 250.0])) == 1
    assert e2.locate(np.array([250.0, 50.0])) == 9
    doors = {frozenset(d.rooms) for d in e2.doors}
    expected = {
        frozenset(p)
        for p in [(1, 2), (2, 3), (1, 4), (3, 6), (2, 5), (4, 5), (5, 6), (5, 8), (7, 8), (8, 9)]
    }
    assert doors == expected
    assert len(e2.doors) == 10
    assert set(e2.goal_rooms.tolist()) == {1, 3, 7, 9}


def _square_room_shape(world, room_id: int) -> tuple:
    """A square room's doorway centres, relative to its centre, under the square's 8 symmetries:
    the smallest sorted tuple, so congruent rooms (rotated or mirrored) get the same value."""
    poly = world.room(room_id).polygon
    c = poly.mean(0)
    pts = [np.asarray(d.center) - c for d in world.doors if room_id in d.rooms]
    forms = []
    for k in range(4):
        rot = np.array(
            [
                [np.cos(k * np.pi / 2), -np.sin(k * np.pi / 2)],
                [np.sin(k * np.pi / 2), np.cos(k * np.pi / 2)],
            ]
        )
        for flip in (1.0, -1.0):
            q = [tuple(np.round(rot @ (p * [flip, 1.0]), 6)) for p in pts]
            forms.append(tuple(sorted(q)))
    return min(forms)


def test_e2_rooms_are_not_congruent_but_e2_symmetric_rooms_are():
    e2 = load_world("e2")
    shapes = [_square_room_shape(e2, r) for r in e2.room_ids.tolist()]
    assert len(set(shapes)) == 9
    sym = load_world("e2-symmetric")
    assert _square_room_shape(sym, 7) == _square_room_shape(sym, 9)
    assert _square_room_shape(sym, 1) == _square_room_shape(sym, 3)


@pytest.mark.parametrize(
    "name,min_width", [("e1", 30.0 - 1e-9), ("e2", 30.0), ("e2-symmetric", 30.0)]
)
def test_doorways_wide_enough(name, min_width):
    world = load_world(name)
    for d in world.doors:
        width = doorway_width(world, d)
        assert width >= min_width, (d, width)
        # and the whole doorway is clear of walls by the robot radius at its centre
        assert seg_dist(np.array(d.center), wall_segments(world)).min() >= 15.0 - 1e-9


def test_doorway_width_helper_sees_a_narrow_door(two_room_text):
    text = mutate(two_room_text, "[[50.0, 40.0], [50.0, 50.0]]", "[[50.0, 32.0], [50.0, 50.0]]")
    w = parse_world(text, SRC)
    assert doorway_width(w, w.doors[0]) == pytest.approx(22.0)


@pytest.mark.parametrize("name,n_routes", [("e1", 6), ("e2", 12), ("e2-symmetric", 12)])
def test_routes_are_shortest(name, n_routes):
    world = load_world(name)
    goals = sorted(world.goal_rooms.tolist())
    assert sorted(world.routes) == sorted((a, b) for a in goals for b in goals if a != b)
    assert len(world.routes) == n_routes
    graph = door_graph(world)
    for a, b in world.routes:
        path = world.route(a, b)
        assert path[0] == a and path[-1] == b
        for u, v in itertools.pairwise(path):
            assert v in graph[u], (a, b, path)
        assert len(path) - 1 == bfs_hops(graph, a)[b]
        assert world.is_shortest(path)
        # each step takes the smallest-id neighbour one door closer to the goal
        dist_to_goal = bfs_hops(graph, b)
        for u, v in itertools.pairwise(path):
            cands = [n for n in graph[u] if dist_to_goal[n] == dist_to_goal[u] - 1]
            assert v == min(cands)


@pytest.mark.parametrize("name", ["e1", "e2"])
def test_hops_and_next_room_match_bfs_hops(name):
    world = load_world(name)
    graph = door_graph(world)
    ids = world.room_ids.tolist()
    for i, a in enumerate(ids):
        dist = bfs_hops(graph, a)
        for j, b in enumerate(ids):
            assert world.hops[i, j] == dist[b]
            nxt = world.next_room[i, j]
            if a == b:
                assert nxt == a
            else:
                assert nxt in graph[a] and bfs_hops(graph, nxt)[b] == dist[b] - 1
        assert world.route(a, a) == [a]


def test_e2_route_examples(e2):
    assert e2.route(1, 9) == [1, 2, 5, 8, 9]
    assert e2.route(7, 3) == [7, 8, 5, 2, 3]
    assert e2.route(1, 7) == [1, 2, 5, 8, 7]  # 2 and 4 tie; the smaller id wins


def test_is_shortest_examples(e1, e2):
    assert e1.is_shortest([1, 4, 2])
    assert not e1.is_shortest([1, 2])  # no door 1-2: a jump
    assert not e1.is_shortest([1, 4, 3, 4, 2])  # detour
    assert not e1.is_shortest([])
    assert e1.is_shortest([3])
    assert e2.is_shortest([1, 2, 3])
    assert not e2.is_shortest([1, 4, 5, 2, 3])  # valid walk, two doors too long
    assert not e2.is_shortest([1, 3])  # non-adjacent
    assert not e2.is_shortest([1, 5, 9])  # diagonal jumps
    assert not e2.is_shortest([4, 7])  # no door 4-7
    assert not e2.is_shortest([1, 0, 2])
    assert e2.is_shortest(np.array([9, 8, 5, 4]))


def test_is_shortest_unknown_ids(e2):
    assert not e2.is_shortest([8, -1])
    assert not e2.is_shortest([1, 99])


@st.composite
def walks(draw, graph):
    start = draw(st.sampled_from(sorted(graph)))
    n = draw(st.integers(0, 7))
    path = [start]
    for _ in range(n):
        path.append(draw(st.sampled_from(sorted(graph[path[-1]]))))
    return path


E2_GRAPH = door_graph(load_world("e2"))
E1_GRAPH = door_graph(load_world("e1"))


@given(walks(E2_GRAPH))
def test_is_shortest_on_random_walks_e2(path):
    world = load_world("e2")
    expected = len(path) - 1 == bfs_hops(E2_GRAPH, path[0])[path[-1]]
    assert world.is_shortest(path) == expected


@given(walks(E1_GRAPH))
def test_is_shortest_on_random_walks_e1(path):
    world = load_world("e1")
    expected = len(path) - 1 == bfs_hops(E1_GRAPH, path[0])[path[-1]]
    assert world.is_shortest(path) == expected


@given(st.lists(st.integers(1, 9), min_size=2, max_size=6))
def test_is_shortest_false_for_any_jump(seq):
    world = load_world("e2")
    jump = any(b not in E2_GRAPH[a] for a, b in itertools.pairwise(seq))
    if jump:
        assert not world.is_shortest(seq)
    else:
        assert world.is_shortest(seq) == (len(seq) - 1 == bfs_hops(E2_GRAPH, seq[0])[seq[-1]])


# --------------------------------------------------------------------------- locate


@pytest.mark.parametrize("name", ["e1", "e2"])
@pytest.mark.parametrize("seed", [0, 1])
def test_locate_matches_point_in_polygon(name, seed):
    world = load_world(name)
    rng = np.random.default_rng(seed)
    w, h = world.size
    pts = rng.uniform([0, 0], [w, h], size=(5000, 2))
    all_edges = np.concatenate([edges_of(r.polygon) for r in world.rooms])
    pts = pts[seg_dist(pts, all_edges).min(1) > 0.5]
    assert len(pts) > 4000
    inside = np.stack([MplPath(r.polygon).contains_points(pts) for r in world.rooms], axis=1)
    assert np.all(inside.sum(1) == 1)  # rooms tile the box
    expected = world.room_ids[np.argmax(inside, axis=1)]
    got = world.locate(pts)
    np.testing.assert_array_equal(got, expected)
    # every room is hit
    assert set(got.tolist()) == set(world.room_ids.tolist())


def test_locate_outside_and_shapes(e1):
    outside = np.array([[-1.0, 10.0], [10.0, -1.0], [166.0, 70.0], [70.0, 151.0]])
    np.testing.assert_array_equal(e1.locate(outside), 0)
    grid = np.stack(np.meshgrid(np.linspace(1, 164, 4), np.linspace(1, 149, 5)), axis=-1)
    out = e1.locate(grid)
    assert out.shape == (5, 4)
    assert out.dtype == np.int64
    np.testing.assert_array_equal(out.ravel(), e1.locate(grid.reshape(-1, 2)))
    assert e1.locate(np.array([27.5, 20.0])).shape == ()
    assert int(e1.locate(np.array([27.5, 20.0]))) == 4
    assert int(e1.locate(np.array([27.5, 100.0]))) == 1
    assert int(e1.locate(np.array([80.0, 70.0]))) == 2
    assert int(e1.locate(np.array([80.0, 120.0]))) == 3  # the L-shaped room's top arm
    assert int(e1.locate(np.array([140.0, 70.0]))) == 3


def test_door_between_and_room_lookup(e2):
    assert set(e2.door_between(5, 8).rooms) == {5, 8}
    assert e2.door_between(8, 5).center == (170.0, 100.0)  # the 5-8 doorway, 70 cm along y = 100
    with pytest.raises(KeyError):
        e2.door_between(4, 7)
    with pytest.raises(KeyError):
        e2.room(10)
    np.testing.assert_array_equal(e2.room_index(np.array([1, 9, 0])), [0, 8, -1])


@given(st.floats(0.5, 164.5), st.floats(0.5, 149.5))
def test_locate_e1_property(x, y):
    world = load_world("e1")
    p = np.array([x, y])
    edges = np.concatenate([edges_of(r.polygon) for r in world.rooms])
    if seg_dist(p, edges).min() < 1e-6:
        return
    hits = [r.id for r in world.rooms if MplPath(r.polygon).contains_point((x, y))]
    assert len(hits) == 1
    assert int(world.locate(p)) == hits[0]


def test_path_length_by_hand(two_room_text, e2):
    two = parse_world(two_room_text)
    # room 1's centroid (25, 25) -> doorway (50, 25) -> room 2's centroid (75, 25)
    assert two.path_length([1, 2]) == pytest.approx(50.0)
    assert two.path_length([2]) == pytest.approx(0.0)
    start = np.array([10.0, 5.0])
    assert two.path_length([1, 2], start) == pytest.approx(np.hypot(40.0, 20.0) + 25.0)
    # E2 1 -> 3: room 1's centre (50, 250) -> 1-2 doorway (100, 270) -> 2-3 doorway (200, 230)
    # -> room 3's centre (250, 250)
    by_hand = 2 * np.hypot(50.0, 20.0) + np.hypot(100.0, 40.0)
    assert e2.path_length(e2.route(1, 3)) == pytest.approx(by_hand)


# --------------------------------------------------------------------------- hostile inputs

ROOM4 = "[[0.0, 0.0], [165.0, 0.0], [165.0, 45.0], [0.0, 45.0]]"


def _room4_with(n_bottom: int, e1_text: str) -> str:
    """E1 with room 4's bottom edge split into `n_bottom` collinear pieces."""
    xs = np.linspace(0.0, 165.0, n_bottom + 1)[:-1]
    bottom = ", ".join(f"[{float(x)!r}, 0.0]" for x in xs)
    return mutate(e1_text, ROOM4, f"[{bottom}, [165.0, 0.0], [165.0, 45.0], [0.0, 45.0]]")


@pytest.mark.parametrize("key", ["size", "rooms[0].polygon", "doors[0].center"])
def test_deep_nesting_is_a_world_error(e1_text, key):
    deep = "[" * 5000 + "]" * 5000
    if key == "size":
        text = mutate(e1_text, "size = [165.0, 150.0]", f"size = {deep}")
    elif key == "doors[0].center":
        text = mutate(
            e1_text, "center = [27.5, 45.0]", "center = " + "{a = " * 3000 + "1" + "}" * 3000
        )
    else:
        text = mutate(e1_text, "[[0.0, 45.0], [55.0, 45.0], [55.0, 150.0], [0.0, 150.0]]", deep)
    with pytest.raises(WorldError, match=r"^broken/world\.toml: .*nested too deeply$"):
        parse_world(text, SRC)


def test_nested_values_are_shown_short(e1_text):
    text = mutate(e1_text, "size = [165.0, 150.0]", "size = " + "[" * 200 + "]" * 200)
    with pytest.raises(WorldError) as info:
        parse_world(text, SRC)
    assert len(str(info.value)) < 200 and "\n" not in str(info.value)


def test_polygon_vertex_limit(e1_text):
    """Up to MAX_POLYGON_VERTICES a polygon is checked (the same world), beyond it refused."""
    from rcnav.env.world import MAX_POLYGON_VERTICES

    many = parse_world(_room4_with(MAX_POLYGON_VERTICES - 3, e1_text), SRC)
    assert len(many.room(4).polygon) == MAX_POLYGON_VERTICES
    np.testing.assert_array_equal(many.locate(np.array([[80.0, 20.0], [80.0, 60.0]])), [4, 2])
    with pytest.raises(
        WorldError, match=rf"rooms\[3\]\.polygon: {MAX_POLYGON_VERTICES + 1} points; at most"
    ):
        parse_world(_room4_with(MAX_POLYGON_VERTICES - 2, e1_text), SRC)


def test_world_vertex_limit(e1_text):
    from rcnav.env.world import MAX_POLYGON_VERTICES, MAX_WORLD_VERTICES

    n = MAX_POLYGON_VERTICES - 1
    wall = ", ".join(f"[{float(x)!r}, 10.0]" for x in np.linspace(20.0, 140.0, n))
    text = e1_text + "".join(f"\n[[walls]]\npoints = [{wall}]\n" for _ in range(6))
    assert 6 * n > MAX_WORLD_VERTICES
    with pytest.raises(WorldError, match=rf"walls\[\d+\]\.points: .*{MAX_WORLD_VERTICES}"):
        parse_world(text, SRC)


def test_byte_order_mark_is_read_past(tmp_path, e1_text):
    path = tmp_path / "bom.toml"
    path.write_bytes(b"\xef\xbb\xbf" + e1_text.encode())
    w = load_world(path)
    e1 = parse_world(e1_text, SRC)
    assert w.n_rooms == e1.n_rooms and w.doors == e1.doors
    for a, b in zip(w.rooms, e1.rooms, strict=True):
        np.testing.assert_array_equal(a.polygon, b.polygon)


@pytest.mark.parametrize(
    "value", ["1e308", "-1e7", "1" + "0" * 400, "nan"], ids=["1e308", "-1e7", "10**400", "nan"]
)
@pytest.mark.parametrize("where", ["doors[0].center", "rooms[0].polygon", "walls[0].points"])
def test_huge_coordinates_are_refused_cleanly(e1_text, value, where):
    old = {
        "doors[0].center": "center = [27.5, 45.0]",
        "rooms[0].polygon": "polygon = [[0.0, 45.0], [55.0, 45.0]",
        "walls[0].points": "points = [[0.0, 45.0], [7.5, 45.0]]",
    }[where]
    new = old.replace("[0.0, 45.0]", f"[{value}, 45.0]").replace("[27.5,", f"[{value},")
    with np.errstate(all="raise"):  # no overflow on the way to the message
        with pytest.raises(WorldError) as info:
            parse_world(mutate(e1_text, old, new), SRC)
    msg = str(info.value)
    assert msg.startswith(f"{SRC}: {where}[0]: ") and len(msg) < 200, msg


def test_integer_of_thousands_of_digits(e1_text):
    text = mutate(e1_text, "id = 3", "id = " + "9" * 5000)
    with pytest.raises(WorldError, match=r"^broken/world\.toml: bad TOML: .*digits"):
        parse_world(text, SRC)
