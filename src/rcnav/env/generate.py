"""Generated worlds: an R x C grid of rooms of drawn sizes, doorways at drawn places along the
shared walls, a connected door graph (a random spanning tree of the grid plus extra doors), goal
rooms, and optional pillars (static disc obstacles).

`generate_world(params, rng)` draws a `GeneratedWorld`, every draw from `rng`; `world_to_toml`
writes it in the format of the built-in worlds (walls as polylines with gaps at the doorways,
rooms as polygons, doors with centres, pillars as `[[obstacles]]` tables); `generate_file`
does both with the stream `world/generate` of a seed's tree and a header naming the command.
Rooms are numbered row by row from the top-left, as in E2. The doorways are redrawn (the whole
layout, if need be) until no two rooms are alike: no room maps onto another by a rotation or a
mirror with every side and doorway within `ALIKE_TOL` (best effort, `ALIKE_ATTEMPTS` layouts).
"""

from __future__ import annotations

import json
import textwrap
from dataclasses import dataclass, field

import numpy as np

from rcnav.env.robot import RobotParams
from rcnav.errors import ConfigError
from rcnav.seeds import SeedTree

#: Width (cm) of every doorway, as in E1 and E2.
DOOR_WIDTH = 40.0
#: Least distance (cm) from a doorway's edge to either end of its wall.
DOOR_END_MARGIN = 10.0
#: Least and greatest room side (cm) with --size; without it sides are drawn from DEFAULT_SIDES.
SIDE_BOUNDS = (70.0, 160.0)
DEFAULT_SIDES = (80.0, 130.0)
SIDE_STEP = 5.0
#: Most rows and most columns of a grid: beyond it rooms alike become hard to avoid (and the
#: world's checks slow).
MAX_GRID_SIDE = 12
#: Fraction of the grid's adjacencies outside the spanning tree that get a door as well.
EXTRA_DOORS = 0.4
#: Radii (cm) pillars are drawn from, and their least gap to walls, doorways and each other:
#: the robot's diameter and a few cm.
PILLAR_RADII = (3.0, 8.0)
PILLAR_CLEARANCE = 2 * RobotParams().radius + 3.0
#: Two rooms are alike when one maps onto the other with every side and doorway within this (cm).
ALIKE_TOL = 5.0
ALIKE_ATTEMPTS = 20
_DOOR_REDRAWS = 50
_PILLAR_TRIES = 500
GOAL_KEYWORDS = ("corners", "all")


@dataclass(frozen=True)
class GenerateParams:
    """What `generate_world` draws: grid shape, optional total size (cm), goals, pillars."""

    rows: int
    cols: int
    size: tuple[float, float] | None = None
    goals: str | int = "corners"
    pillars: int = 0
    extra_doors: float = EXTRA_DOORS

    def __post_init__(self) -> None:
        r, c = self.rows, self.cols
        if not all(isinstance(v, int) and 1 <= v <= MAX_GRID_SIDE for v in (r, c)) or r * c < 2:
            raise ConfigError(
                f"--rooms {r}x{c}: rows and columns must be in [1, {MAX_GRID_SIDE}], "
                "at least two rooms"
            )
        if self.size is not None:
            lo, hi = SIDE_BOUNDS
            for total, n, what in ((self.size[0], c, "width"), (self.size[1], r, "height")):
                if not (np.isfinite(total) and n * lo <= total <= n * hi):
                    raise ConfigError(
                        f"--size {self.size[0]:g}x{self.size[1]:g}: a {what} of {n} rooms must "
                        f"be in [{n * lo:g}, {n * hi:g}] cm (rooms {lo:g} to {hi:g} cm a side)"
                    )
        g = self.goals
        if isinstance(g, str):
            if g not in GOAL_KEYWORDS:
                raise ConfigError(f"--goals {g!r}: expected corners, all or a number of rooms")
        elif isinstance(g, bool) or not isinstance(g, int) or not 2 <= g <= r * c:
            raise ConfigError(f"--goals {g!r}: the number of goal rooms must be in [2, {r * c}]")
        if isinstance(self.pillars, bool) or not isinstance(self.pillars, int) or self.pillars < 0:
            raise ConfigError(f"--pillars {self.pillars!r}: expected an integer >= 0")
        if not 0.0 <= self.extra_doors <= 1.0:
            raise ConfigError(f"extra_doors: must be in [0, 1], got {self.extra_doors!r}")


@dataclass(frozen=True)
class GenDoor:
    """A doorway between rooms `rooms` (ids, smaller first) on a vertical ("x") or horizontal
    ("y") wall, its centre `offset` cm from the wall's lower or left end `start` (x, y)."""

    rooms: tuple[int, int]
    axis: str
    start: tuple[float, float]
    length: float
    offset: float

    @property
    def center(self) -> tuple[float, float]:
        """The doorway's centre (x, y)."""
        x, y = self.start
        return (x, y + self.offset) if self.axis == "x" else (x + self.offset, y)


@dataclass(frozen=True)
class Pillar:
    """A static disc obstacle: centre (x, y) and radius, cm."""

    center: tuple[float, float]
    radius: float


@dataclass(frozen=True, eq=False)
class GeneratedWorld:
    """A drawn grid world: column edges xs (C + 1,) left to right, row edges ys (R + 1,) top to
    bottom, doors, goal room ids, wall polylines (each (2, 2)) and pillars."""

    name: str
    xs: np.ndarray = field(repr=False)
    ys: np.ndarray = field(repr=False)
    doors: tuple[GenDoor, ...] = field(repr=False)
    goals: tuple[int, ...]
    walls: tuple[np.ndarray, ...] = field(repr=False)
    pillars: tuple[Pillar, ...] = ()
    n_tree_doors: int = 0

    @property
    def shape(self) -> tuple[int, int]:
        """Rows and columns (R, C)."""
        return len(self.ys) - 1, len(self.xs) - 1

    @property
    def size(self) -> tuple[float, float]:
        """Width and height (cm)."""
        return float(self.xs[-1]), float(self.ys[0])

    def room_rect(self, room_id: int) -> tuple[float, float, float, float]:
        """(x0, y0, x1, y1) of a room, ids 1..R*C row by row from the top-left."""
        r, c = divmod(room_id - 1, self.shape[1])
        return float(self.xs[c]), float(self.ys[r + 1]), float(self.xs[c + 1]), float(self.ys[r])

    @property
    def segments(self) -> np.ndarray:
        """Every wall segment, the outer boundary included, (S, 4) rows [x0, y0, x1, y1]."""
        w, h = self.size
        outer = [[0, 0, w, 0], [w, 0, w, h], [w, h, 0, h], [0, h, 0, 0]]
        return np.array(outer + [p.ravel().tolist() for p in self.walls], dtype=np.float64)


def _draw_sides(n: int, total: float | None, rng: np.random.Generator) -> np.ndarray:
    """n room sides (cm): drawn from DEFAULT_SIDES in SIDE_STEP steps, or summing to `total`
    within SIDE_BOUNDS (equal sides if 200 draws miss the bounds)."""
    if total is None:
        lo, hi = DEFAULT_SIDES
        return lo + SIDE_STEP * rng.integers(0, int((hi - lo) / SIDE_STEP) + 1, size=n)
    for _ in range(200):
        u = np.cumsum(rng.uniform(0.75, 1.25, size=n))
        edges = np.concatenate([[0.0], np.round(total * u[:-1] / u[-1]), [total]])
        sides = np.diff(edges)
        if np.all((sides >= SIDE_BOUNDS[0]) & (sides <= SIDE_BOUNDS[1])):
            return sides
    return np.full(n, total / n)


def _door_graph(rows: int, cols: int, extra: float, rng: np.random.Generator) -> tuple[list, int]:
    """Room-index pairs with a door: a random spanning tree of the grid's adjacencies (shuffled
    Kruskal) and round(extra * the rest) more; and the number of tree doors."""
    edges = [(r * cols + c, r * cols + c + 1) for r in range(rows) for c in range(cols - 1)]
    edges += [(r * cols + c, (r + 1) * cols + c) for r in range(rows - 1) for c in range(cols)]
    parent = list(range(rows * cols))

    def root(i: int) -> int:
        while parent[i] != i:
            parent[i] = parent[parent[i]]
            i = parent[i]
        return i

    tree, rest = [], []
    for k in rng.permutation(len(edges)):
        a, b = edges[k]
        ra, rb = root(a), root(b)
        if ra == rb:
            rest.append(edges[k])
        else:
            parent[ra] = rb
            tree.append(edges[k])
    return tree + rest[: int(round(extra * len(rest)))], len(tree)


def _draw_offset(length: float, rng: np.random.Generator) -> float:
    """A doorway centre's distance (whole cm) from its wall's end, clear of both ends."""
    lo = DOOR_END_MARGIN + DOOR_WIDTH / 2
    return float(np.ceil(lo) + rng.integers(0, int(np.floor(length - lo) - np.ceil(lo)) + 1))


def _place_door(xs, ys, a: int, b: int, cols: int, rng: np.random.Generator) -> GenDoor:
    """The doorway between room indices a < b (neighbours) at a drawn place on their wall."""
    ra, ca = divmod(a, cols)
    if b // cols == ra:  # side by side: the wall x = xs[ca + 1]
        start, length, axis = (float(xs[ca + 1]), float(ys[ra + 1])), ys[ra] - ys[ra + 1], "x"
    else:  # one above the other: the wall y = ys[ra + 1]
        start, length, axis = (float(xs[ca]), float(ys[ra + 1])), xs[ca + 1] - xs[ca], "y"
    return GenDoor((a + 1, b + 1), axis, start, float(length), _draw_offset(length, rng))


def _wall_pieces(xs: np.ndarray, ys: np.ndarray, doors: tuple[GenDoor, ...]) -> list[np.ndarray]:
    """The inner walls: each grid line between rooms, cut at its doorways, as (2, 2) pieces;
    the vertical lines left to right, then the horizontal ones top to bottom."""
    w, h = float(xs[-1]), float(ys[0])
    lines = [("x", float(x), h) for x in xs[1:-1]] + [("y", float(y), w) for y in ys[1:-1]]
    out = []
    for axis, at, end in lines:
        cuts = sorted(
            d.center[1 if axis == "x" else 0]
            for d in doors
            if d.axis == axis and d.start[0 if axis == "x" else 1] == at
        )
        bounds = [0.0]
        for c in cuts:
            bounds += [c - DOOR_WIDTH / 2, c + DOOR_WIDTH / 2]
        bounds.append(end)
        for lo, hi in zip(bounds[::2], bounds[1::2], strict=True):
            pts = [[at, lo], [at, hi]] if axis == "x" else [[lo, at], [hi, at]]
            out.append(np.array(pts, dtype=np.float64))
    return out


def room_signature(gen: GeneratedWorld, room_id: int) -> tuple[np.ndarray, np.ndarray]:
    """A room's sides (w, h) and its doorway centres relative to its lower-left corner (k, 2)."""
    x0, y0, x1, y1 = gen.room_rect(room_id)
    pts = [(d.center[0] - x0, d.center[1] - y0) for d in gen.doors if room_id in d.rooms]
    return np.array([x1 - x0, y1 - y0]), np.array(pts, dtype=np.float64).reshape(-1, 2)


def _alike(a: tuple[np.ndarray, np.ndarray], b: tuple[np.ndarray, np.ndarray]) -> bool:
    """Whether room signature a maps onto b by one of the rectangle's 8 symmetries: sides and
    doorways within ALIKE_TOL, a doorway's place along its side measured from either end."""
    (dims_a, pts_a), (dims_b, pts_b) = a, b
    if len(pts_a) != len(pts_b):
        return False
    for transpose in (False, True):
        dims = dims_a[::-1] if transpose else dims_a
        if np.any(np.abs(dims - dims_b) > ALIKE_TOL):
            continue
        base = pts_a[:, ::-1] if transpose else pts_a
        for fx in (False, True):
            for fy in (False, True):
                p = base.copy()
                if fx:
                    p[:, 0] = dims[0] - p[:, 0]
                if fy:
                    p[:, 1] = dims[1] - p[:, 1]
                # (k, k) L-inf distances, measured from the lower-left corners or from the
                # upper-right ones (a doorway's place along its side, from either end)
                d = np.minimum(
                    np.abs(p[:, None] - pts_b[None]).max(-1),
                    np.abs((dims - p)[:, None] - (dims_b - pts_b)[None]).max(-1),
                )
                if np.all(d.min(1) <= ALIKE_TOL) and np.all(d.min(0) <= ALIKE_TOL):
                    return True
    return False


def alike_rooms(gen: GeneratedWorld, among: set[int] | None = None) -> set[tuple[int, int]]:
    """Pairs of room ids (i < j) that are alike (`ALIKE_TOL`); with `among`, only the pairs with
    a room in it."""
    n = gen.shape[0] * gen.shape[1]
    sig = [room_signature(gen, i) for i in range(1, n + 1)]
    dims = np.sort([s[0] for s in sig], axis=1)
    count = np.array([len(s[1]) for s in sig])
    # only rooms of about the same sides and as many doorways can be alike
    near = (np.abs(dims[:, None] - dims[None]).max(-1) <= ALIKE_TOL) & (count[:, None] == count)
    if among is not None:
        mask = np.isin(np.arange(1, n + 1), list(among))
        near &= mask[:, None] | mask[None]
    i, j = np.nonzero(np.triu(near, 1))
    pairs = zip(i.tolist(), j.tolist(), strict=True)
    return {(a + 1, b + 1) for a, b in pairs if _alike(sig[a], sig[b])}


def _layout(params: GenerateParams, name: str, rng: np.random.Generator) -> GeneratedWorld:
    """Sides, door graph and doorways; doorways of alike rooms redrawn, then whole layouts."""
    rows, cols = params.rows, params.cols
    total = params.size or (None, None)
    for _ in range(ALIKE_ATTEMPTS):
        xs = np.concatenate([[0.0], np.cumsum(_draw_sides(cols, total[0], rng))])
        heights = _draw_sides(rows, total[1], rng)
        ys = np.concatenate([[0.0], np.cumsum(heights)])[::-1].copy()
        pairs, n_tree = _door_graph(rows, cols, params.extra_doors, rng)
        pairs = sorted(pairs, key=lambda p: (p[0] // cols != p[1] // cols, p))
        doors = tuple(_place_door(xs, ys, a, b, cols, rng) for a, b in pairs)
        gen = GeneratedWorld(name, xs, ys, doors, (), (), n_tree_doors=n_tree)
        alike = alike_rooms(gen)
        for _ in range(_DOOR_REDRAWS):
            if not alike:
                return gen
            # redraw the doorways of one room of each alike pair, then check the rooms they open
            pick = rng.integers(0, 2, len(alike))
            redo = {pair[k] for pair, k in zip(sorted(alike), pick, strict=True)}
            doors = tuple(
                GenDoor(d.rooms, d.axis, d.start, d.length, _draw_offset(d.length, rng))
                if redo.intersection(d.rooms)
                else d
                for d in doors
            )
            changed = {i for d in doors if redo.intersection(d.rooms) for i in d.rooms}
            gen = GeneratedWorld(name, xs, ys, doors, (), (), n_tree_doors=n_tree)
            alike = {p for p in alike if not changed.intersection(p)} | alike_rooms(gen, changed)
        if not alike:
            return gen
    return gen


def _goal_rooms(params: GenerateParams, rng: np.random.Generator) -> tuple[int, ...]:
    """The goal room ids: the corner rooms, every room, or `params.goals` rooms drawn."""
    rows, cols, g = params.rows, params.cols, params.goals
    n = rows * cols
    if g == "corners":
        return tuple(sorted({1, cols, n - cols + 1, n}))
    if g == "all":
        return tuple(range(1, n + 1))
    return tuple(int(i) + 1 for i in np.sort(rng.choice(n, size=g, replace=False)))


def _place_pillars(gen: GeneratedWorld, k: int, rng: np.random.Generator) -> tuple[Pillar, ...]:
    """k discs in rooms drawn at random, each PILLAR_CLEARANCE clear of every wall, doorway and
    other pillar; ConfigError once _PILLAR_TRIES draws in a row miss."""
    segs = gen.segments
    a, ab = segs[:, :2], segs[:, 2:] - segs[:, :2]
    doors = np.array([d.center for d in gen.doors]).reshape(-1, 2)
    n_rooms = gen.shape[0] * gen.shape[1]
    out: list[Pillar] = []
    misses = 0
    while len(out) < k and misses < _PILLAR_TRIES:
        misses += 1
        x0, y0, x1, y1 = gen.room_rect(int(rng.integers(n_rooms)) + 1)
        r = float(np.round(2 * rng.uniform(*PILLAR_RADII)) / 2)
        m = r + PILLAR_CLEARANCE
        c = np.round(2 * rng.uniform((x0 + m, y0 + m), (x1 - m, y1 - m))) / 2
        t = np.clip(((c - a) * ab).sum(1) / (ab**2).sum(1), 0.0, 1.0)
        if np.hypot(*(a + t[:, None] * ab - c).T).min() < m:
            continue
        if len(doors) and np.hypot(*(doors - c).T).min() < m + DOOR_WIDTH / 2:
            continue
        if any(np.hypot(*(c - p.center)) < m + p.radius for p in out):
            continue
        out.append(Pillar((float(c[0]), float(c[1])), r))
        misses = 0
    if len(out) < k:
        raise ConfigError(
            f"--pillars {k}: only {len(out)} fit in this world {PILLAR_CLEARANCE:g} cm clear of "
            "the walls, doorways and each other"
        )
    return tuple(out)


def generate_world(
    params: GenerateParams, rng: np.random.Generator, name: str = "generated"
) -> GeneratedWorld:
    """Draw a world: layout, then goal rooms, then pillars (so the pillars leave the rest as
    it is without them)."""
    gen = _layout(params, name, rng)
    goals = _goal_rooms(params, rng)
    walls = tuple(_wall_pieces(gen.xs, gen.ys, gen.doors))
    gen = GeneratedWorld(name, gen.xs, gen.ys, gen.doors, goals, walls, (), gen.n_tree_doors)
    pillars = _place_pillars(gen, params.pillars, rng) if params.pillars else ()
    return GeneratedWorld(name, gen.xs, gen.ys, gen.doors, goals, walls, pillars, gen.n_tree_doors)


def _num(v: float) -> str:
    return repr(round(float(v), 3))


def _pair(p) -> str:
    return f"[{_num(p[0])}, {_num(p[1])}]"


def world_to_toml(gen: GeneratedWorld, header: str = "", pillars: bool = True) -> str:
    """The world file text: `header` as comment lines, then name, size, walls, rooms, doors
    and (with `pillars`) the pillars as `[[obstacles]]` discs."""
    out = [f"# {line}".rstrip() for line in header.splitlines()]
    w, h = gen.size
    out += [f"name = {json.dumps(gen.name)}", f"size = {_pair((w, h))}", ""]
    for p in gen.walls:
        out += ["[[walls]]", f"points = [{_pair(p[0])}, {_pair(p[1])}]"]
    out.append("")
    for rid in range(1, gen.shape[0] * gen.shape[1] + 1):
        x0, y0, x1, y1 = gen.room_rect(rid)
        corners = ", ".join(_pair(q) for q in ((x0, y0), (x1, y0), (x1, y1), (x0, y1)))
        out += ["[[rooms]]", f"id = {rid}", f"polygon = [{corners}]"]
        if rid in gen.goals:
            out.append("goal = true")
    out.append("")
    for d in gen.doors:
        out += ["[[doors]]", f"rooms = [{d.rooms[0]}, {d.rooms[1]}]", f"center = {_pair(d.center)}"]
    if pillars and gen.pillars:
        out.append("")
        for p in gen.pillars:
            out += [
                "[[obstacles]]",
                'shape = "disc"',
                f"center = {_pair(p.center)}",
                f"radius = {_num(p.radius)}",
            ]
    return "\n".join(out) + "\n"


def generate_command(params: GenerateParams, seed: int) -> str:
    """The `rcnav world generate` options that draw this world again (no --out)."""
    size = f" --size {params.size[0]:g}x{params.size[1]:g}" if params.size else ""
    return (
        f"rcnav world generate --seed {seed} --rooms {params.rows}x{params.cols}{size} "
        f"--goals {params.goals} --pillars {params.pillars}"
    )


def describe(gen: GeneratedWorld) -> str:
    """A few lines on a generated world (its file's header after the command)."""
    (rows, cols), (w, h) = gen.shape, gen.size
    n_extra = len(gen.doors) - gen.n_tree_doors
    k = len(gen.pillars)
    pillars = f"{k} pillar{'s' * (k != 1)}" if k else "No pillars"
    text = (
        f"{rows} x {cols} rooms on {w:g} x {h:g} cm: column widths "
        f"{', '.join(f'{v:g}' for v in np.diff(gen.xs))}, row heights "
        f"{', '.join(f'{v:g}' for v in -np.diff(gen.ys))} from the top; rooms numbered row by "
        f"row from the top-left. {len(gen.doors)} doorways {DOOR_WIDTH:g} cm wide at drawn places "
        f"(a random spanning tree of the grid and {n_extra} more). Goal rooms "
        f"{', '.join(map(str, gen.goals))}. {pillars}. Lengths in cm, origin lower-left, y up."
    )
    return textwrap.fill(text, 98)


def generate_file(
    params: GenerateParams, seed: int, pillars: bool = True
) -> tuple[GeneratedWorld, str]:
    """The world of `rcnav world generate` and its file's text: drawn from the stream
    `world/generate` of the seed's tree, named gen-RxC-seedS, with a header naming the command
    (the pillars left out of the text with `pillars` false)."""
    rng = SeedTree(seed).child("world", "generate").generator()
    gen = generate_world(params, rng, name=f"gen-{params.rows}x{params.cols}-seed{seed}")
    header = f"Generated by `{generate_command(params, seed)}`.\n{describe(gen)}"
    return gen, world_to_toml(gen, header, pillars)


__all__ = [
    "ALIKE_TOL",
    "DOOR_WIDTH",
    "GOAL_KEYWORDS",
    "MAX_GRID_SIDE",
    "PILLAR_CLEARANCE",
    "SIDE_BOUNDS",
    "GenDoor",
    "GenerateParams",
    "GeneratedWorld",
    "Pillar",
    "alike_rooms",
    "generate_command",
    "generate_world",
    "generate_file",
    "room_signature",
    "world_to_toml",
]
