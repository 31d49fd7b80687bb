"""World TOML files: reading, validating, built-in worlds, and the world stamp of saved files.

`parse_world` checks every field (WorldError naming the file and the field), then the geometry as
a whole (`rcnav.env.world_checks.check_geometry`) and the obstacles in the free space clear of the
doorways (`rcnav.env.obstacles.check_obstacles`). The public names here
are re-exported by `rcnav.env.world`.
"""

from __future__ import annotations

import hashlib
import reprlib
import tomllib
from importlib import resources
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from rcnav.env.obstacles import Obstacle, check_obstacles
from rcnav.env.world_checks import check_geometry
from rcnav.errors import FileFormatError, WorldError

if TYPE_CHECKING:
    from rcnav.env.world import World

BUILTIN_WORLDS = ("e1", "e2", "e2-symmetric")
#: Largest world side (cm) and room id a world file may give (the room lookup table, the grids).
MAX_SIZE = 10_000.0
MAX_ROOM_ID = 100_000
#: Largest |coordinate| (cm) a world file may give, door centres included.
MAX_COORDINATE = 1e6
#: Most vertices one room polygon or wall may have, and all rooms and walls of a world together.
MAX_POLYGON_VERTICES = 1_000
MAX_WORLD_VERTICES = 5_000
_BOM = "\ufeff"
# the keys a world file may hold, at the top and in each table
_KEYS = {
    "": {"name", "size", "walls", "rooms", "doors", "obstacles"},
    "walls": {"points"},
    "rooms": {"id", "polygon", "goal"},
    "doors": {"rooms", "center"},
    "obstacles": {
        "shape",
        "center",
        "radius",
        "size",
        "velocity",
        "waypoints",
        "speed",
        "may_block_door",
    },
}
#: Most obstacles, and waypoints of one obstacle, a world file may give.
MAX_OBSTACLES = 1_000
MAX_WAYPOINTS = 100


def _orient(ax, ay, bx, by, cx, cy) -> np.ndarray:
    """Sign of the turn a -> b -> c (-1, 0, 1), 0 within 1e-12."""
    v = (bx - ax) * (cy - ay) - (by - ay) * (cx - ax)
    return np.where(np.abs(v) < 1e-12, 0, np.sign(v))


def _self_intersecting(poly: np.ndarray) -> bool:
    """Whether two edges of a polygon (n, 2) that are not neighbours touch or cross."""
    n = len(poly)
    a, b = poly, np.roll(poly, -1, axis=0)
    lo, hi = np.minimum(a, b) - 1e-12, np.maximum(a, b) + 1e-12
    for i in range(n - 2):
        j = np.arange(i + 2, n - 1 if i == 0 else n)  # edges after i that are not its neighbours
        if j.size == 0:
            continue
        p1, p2, p3, p4 = a[i], b[i], a[j], b[j]
        o1 = _orient(*p1, *p2, p3[:, 0], p3[:, 1])
        o2 = _orient(*p1, *p2, p4[:, 0], p4[:, 1])
        o3 = _orient(p3[:, 0], p3[:, 1], p4[:, 0], p4[:, 1], *p1)
        o4 = _orient(p3[:, 0], p3[:, 1], p4[:, 0], p4[:, 1], *p2)

        def on(lo_, hi_, c):  # c (k, 2) or (2,) within the boxes lo_, hi_
            return np.all((lo_ <= c) & (c <= hi_), axis=-1)

        touch = (
            ((o1 == 0) & on(lo[i], hi[i], p3))
            | ((o2 == 0) & on(lo[i], hi[i], p4))
            | ((o3 == 0) & on(lo[j], hi[j], p1))
            | ((o4 == 0) & on(lo[j], hi[j], p2))
        )
        if np.any(((o1 != o2) & (o3 != o4)) | touch):
            return True
    return False


def _short(value: object) -> str:
    """A repr of a value from a file, cut short (deep or long values stay one short line)."""
    r = reprlib.Repr()
    r.maxlevel, r.maxlist, r.maxdict, r.maxstring, r.maxother = 3, 6, 4, 60, 60
    return r.repr(value)


class _Reader:
    """Typed access to parsed TOML that names the file and the field in every error."""

    def __init__(self, source: str):
        self.source = source
        self.vertices = 0  # of the rooms and walls read so far

    def fail(self, where: str, msg: str) -> WorldError:
        return WorldError(f"{self.source}: {where}: {msg}")

    def number(self, value, where: str) -> float:
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise self.fail(where, f"expected a number, got {_short(value)}")
        try:
            v = float(value)
        except OverflowError:  # an integer beyond any float
            v = float("inf")
        if not np.isfinite(v):
            raise self.fail(where, f"must be finite, got {_short(value)}")
        return v

    def coordinate(self, value, where: str) -> float:
        v = self.number(value, where)
        if abs(v) > MAX_COORDINATE:
            raise self.fail(where, f"coordinates must be within +-{MAX_COORDINATE:g} cm, got {v:g}")
        return v

    def points(self, value, where: str, min_len: int, count: bool = True) -> np.ndarray:
        if not isinstance(value, list) or len(value) < min_len:
            raise self.fail(where, f"expected a list of at least {min_len} [x, y] points")
        if count:
            if len(value) > MAX_POLYGON_VERTICES:
                raise self.fail(
                    where, f"{len(value)} points; at most {MAX_POLYGON_VERTICES} are allowed"
                )
            self.vertices += len(value)
            if self.vertices > MAX_WORLD_VERTICES:
                raise self.fail(
                    where,
                    f"the rooms and walls have more than {MAX_WORLD_VERTICES} points in all",
                )
        out = []
        for k, p in enumerate(value):
            if not isinstance(p, list) or len(p) != 2:
                raise self.fail(f"{where}[{k}]", f"expected [x, y], got {_short(p)}")
            out.append(
                [self.coordinate(p[0], f"{where}[{k}]"), self.coordinate(p[1], f"{where}[{k}]")]
            )
        return np.array(out, dtype=np.float64)

    def table_list(self, doc: dict, key: str) -> list:
        value = doc.get(key, [])
        if not isinstance(value, list) or not all(isinstance(t, dict) for t in value):
            raise self.fail(key, f"expected an array of tables [[{key}]]")
        return value


def parse_world(text: str, source: str = "<string>") -> World:
    """Parse and validate world TOML text; raises WorldError naming `source` and the field."""
    # imported here, not above: rcnav.env.world imports this module to re-export its names
    from rcnav.env.world import Door, Room, World, polygon_area

    r = _Reader(source)
    try:
        # a byte-order mark (as some editors write) is no TOML; it is read past
        doc = tomllib.loads(text.removeprefix(_BOM))
    except tomllib.TOMLDecodeError as e:
        raise WorldError(f"{source}: bad TOML: {e}") from None
    except RecursionError:
        raise WorldError(f"{source}: bad TOML: arrays or tables nested too deeply") from None
    except ValueError as e:  # an integer of thousands of digits
        raise WorldError(f"{source}: bad TOML: {e}") from None

    name = doc.get("name")
    if not isinstance(name, str) or not name:
        raise r.fail("name", "expected a non-empty string")
    size_raw = doc.get("size")
    if not isinstance(size_raw, list) or len(size_raw) != 2:
        raise r.fail("size", "expected [width, height]")
    size = (r.number(size_raw[0], "size[0]"), r.number(size_raw[1], "size[1]"))
    if min(size) <= 0 or max(size) > MAX_SIZE:
        raise r.fail(
            "size", f"width and height must be positive and at most {MAX_SIZE:g}, got {list(size)}"
        )
    w, h = size

    def check_inside(pts: np.ndarray, where: str) -> None:
        bad = np.flatnonzero((pts[:, 0] < 0) | (pts[:, 0] > w) | (pts[:, 1] < 0) | (pts[:, 1] > h))
        if bad.size:
            p = pts[bad[0]]
            raise r.fail(
                f"{where}[{bad[0]}]", f"point ({p[0]:g}, {p[1]:g}) outside size {w:g} x {h:g}"
            )

    walls = []
    for i, wall in enumerate(r.table_list(doc, "walls")):
        pts = r.points(wall.get("points"), f"walls[{i}].points", 2)
        check_inside(pts, f"walls[{i}].points")
        if np.any(np.hypot(*np.diff(pts, axis=0).T) == 0):
            raise r.fail(f"walls[{i}].points", "zero-length segment")
        walls.append(pts)

    rooms: list[Room] = []
    seen: set[int] = set()
    for i, room in enumerate(r.table_list(doc, "rooms")):
        rid = room.get("id")
        if isinstance(rid, bool) or not isinstance(rid, int) or not 0 < rid <= MAX_ROOM_ID:
            raise r.fail(
                f"rooms[{i}].id",
                f"expected a positive integer (at most {MAX_ROOM_ID}), got {_short(rid)}",
            )
        if rid in seen:
            raise r.fail(f"rooms[{i}].id", f"duplicate room id {rid}")
        seen.add(rid)
        poly = r.points(room.get("polygon"), f"rooms[{i}].polygon", 3)
        if len(poly) > 3 and np.array_equal(poly[0], poly[-1]):
            poly = poly[:-1]  # an explicitly closed ring
        check_inside(poly, f"rooms[{i}].polygon")
        if polygon_area(poly) <= 0:
            raise r.fail(f"rooms[{i}].polygon", "zero area")
        if _self_intersecting(poly):
            raise r.fail(f"rooms[{i}].polygon", "self-intersecting")
        goal = room.get("goal", False)
        if not isinstance(goal, bool):
            raise r.fail(f"rooms[{i}].goal", f"expected true or false, got {_short(goal)}")
        rooms.append(Room(id=rid, polygon=poly, goal=goal))
    if len(rooms) < 2:
        raise r.fail("rooms", f"need at least 2 rooms, got {len(rooms)}")
    n_goal = sum(room.goal for room in rooms)
    if n_goal < 2:
        raise r.fail("rooms", f"need at least two goal rooms (goal = true), got {n_goal}")

    doors = []
    for i, door in enumerate(r.table_list(doc, "doors")):
        pair = door.get("rooms")
        if (
            not isinstance(pair, list)
            or len(pair) != 2
            or not all(isinstance(x, int) and not isinstance(x, bool) for x in pair)
        ):
            raise r.fail(f"doors[{i}].rooms", f"expected two room ids, got {_short(pair)}")
        for x in pair:
            if x not in seen:
                raise r.fail(f"doors[{i}].rooms", f"unknown room id {x}")
        if pair[0] == pair[1]:
            raise r.fail(f"doors[{i}].rooms", f"a door joins two different rooms, got {pair}")
        if any(set(pair) == set(d.rooms) for d in doors):
            raise r.fail(f"doors[{i}].rooms", f"a second door between rooms {pair}")
        c = r.points([door.get("center")], f"doors[{i}].center", 1, count=False)[0]
        check_inside(c[None], f"doors[{i}].center")
        doors.append(Door(rooms=(pair[0], pair[1]), center=(float(c[0]), float(c[1]))))

    obstacles = _read_obstacles(r, r.table_list(doc, "obstacles"))

    for key in sorted(set(doc) - _KEYS[""]):
        raise r.fail(key, f"unknown key (a world file has {', '.join(sorted(_KEYS['']))})")
    for table in ("walls", "rooms", "doors"):
        for i, t in enumerate(r.table_list(doc, table)):
            for key in sorted(set(t) - _KEYS[table]):
                raise r.fail(
                    f"{table}[{i}].{key}",
                    f"unknown key (a [[{table}]] table has {', '.join(sorted(_KEYS[table]))})",
                )

    world = World(
        name=name,
        size=size,
        walls=tuple(walls),
        rooms=tuple(rooms),
        doors=tuple(doors),
        source=source,
        sha256=hashlib.sha256(text.encode()).hexdigest(),
        obstacles=obstacles,
    )
    check_geometry(world, r.fail)
    check_obstacles(world, obstacles, r.fail)
    return world


def _read_obstacles(r: _Reader, tables: list) -> tuple[Obstacle, ...]:
    """The [[obstacles]] tables, each field's type and presence checked (the geometry later)."""
    if len(tables) > MAX_OBSTACLES:
        raise r.fail("obstacles", f"{len(tables)} obstacles; at most {MAX_OBSTACLES} are allowed")
    out = []
    for i, t in enumerate(tables):
        where = f"obstacles[{i}]"
        for key in sorted(set(t) - _KEYS["obstacles"]):
            raise r.fail(
                f"{where}.{key}",
                f"unknown key (an [[obstacles]] table has {', '.join(sorted(_KEYS['obstacles']))})",
            )
        shape = t.get("shape")
        if shape not in ("disc", "box"):
            raise r.fail(f"{where}.shape", f"expected 'disc' or 'box', got {_short(shape)}")
        if "center" not in t:
            raise r.fail(f"{where}.center", "missing (the centre [x, y] in cm)")
        center = r.points([t["center"]], f"{where}.center", 1, count=False)[0]
        need, other = ("radius", "size") if shape == "disc" else ("size", "radius")
        if need not in t:
            raise r.fail(f"{where}.{need}", f"missing (a {shape} needs its {need})")
        if other in t:
            raise r.fail(f"{where}.{other}", f"not for a {shape} (give its {need})")
        radius, size = 0.0, (0.0, 0.0)
        if shape == "disc":
            radius = r.number(t["radius"], f"{where}.radius")
        else:
            size = tuple(r.points([t["size"]], f"{where}.size", 1, count=False)[0].tolist())
        velocity = None
        if "velocity" in t:
            velocity = tuple(
                r.points([t["velocity"]], f"{where}.velocity", 1, count=False)[0].tolist()
            )
        waypoints: tuple = ()
        if "waypoints" in t:
            wp = t["waypoints"]
            if isinstance(wp, list) and len(wp) > MAX_WAYPOINTS:
                raise r.fail(f"{where}.waypoints", f"at most {MAX_WAYPOINTS} points")
            waypoints = tuple(
                map(tuple, r.points(wp, f"{where}.waypoints", 2, count=False).tolist())
            )
        if "speed" in t and "waypoints" not in t:
            raise r.fail(f"{where}.speed", "only with waypoints (a straight mover has velocity)")
        if "waypoints" in t and "speed" not in t:
            raise r.fail(f"{where}.speed", "missing (waypoints need a speed in cm/s)")
        speed = r.number(t["speed"], f"{where}.speed") if "speed" in t else 0.0
        block = t.get("may_block_door", False)
        if not isinstance(block, bool):
            raise r.fail(f"{where}.may_block_door", f"expected true or false, got {_short(block)}")
        out.append(
            Obstacle(
                shape,
                (float(center[0]), float(center[1])),
                radius=radius,
                size=size,
                velocity=velocity,
                waypoints=waypoints,
                speed=speed,
                may_block_door=block,
            )
        )
    return tuple(out)


def check_world_stamp(stamp: object, world: World, source: str, made: str) -> None:
    """Check a saved file's field 'world' (name, source, sha256) against `world`: FileFormatError
    naming `source` and saying where the file was `made` ("recorded", "trained")."""
    if not isinstance(stamp, dict):
        raise FileFormatError(
            f"{source}: field 'world' must be a JSON object (name, source, sha256), "
            f"got {_short(stamp)}"
        )
    if stamp.get("sha256") != world.sha256:
        raise FileFormatError(
            f"{source}: field 'world.sha256' does not match world {world.name!r} "
            f"({world.source}): it was {made} in {_short(stamp.get('name'))}"
        )


def builtin_world_path(name: str) -> Path:
    """Path of a built-in world file by name (one of `BUILTIN_WORLDS`)."""
    return Path(str(resources.files("rcnav.env") / "worlds" / f"{name}.toml"))


def load_world(spec: str | Path) -> World:
    """Load a world by built-in name (e1, e2, e2-symmetric) or by path to a TOML file."""
    spec_s = str(spec)
    if spec_s in BUILTIN_WORLDS:
        path = builtin_world_path(spec_s)
        return parse_world(path.read_text(encoding="utf-8"), source=spec_s)
    path = Path(spec_s)
    if not path.is_file():
        raise WorldError(
            f"{spec_s}: no such world file (built-in worlds: {', '.join(BUILTIN_WORLDS)})"
        )
    try:
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as e:
        raise WorldError(f"{spec_s}: cannot read ({e})") from None
    return parse_world(text, source=str(path))
