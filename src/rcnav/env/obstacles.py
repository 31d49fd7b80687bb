"""Obstacles: discs and axis-aligned boxes, static or moving, that the robots' rays see and bodies
hit as they do the walls.

A moving obstacle either goes in a straight line at its `velocity` and bounces off the walls and
the other obstacles (a specular reflection about the contact normal), or goes round a loop of
`waypoints` at `speed` (ignoring everything: its path is checked clear of the walls). Obstacles
ignore the robots: a robot in the way is pushed aside. Here: the `Obstacle` record, its checks
against a world (`check_obstacles`), the kernels' arrays (`obstacle_arrays`) and motion
(`advance_obstacles`), and `random_discs`, seeded random discs placed clear of the doorways and
of given start poses.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numba as nb
import numpy as np

from rcnav.env.geometry import min_distance_to_segments, shape_depth, shape_segment_depth
from rcnav.errors import ConfigError

if TYPE_CHECKING:
    from rcnav.env.world import World

SHAPES = ("disc", "box")
#: The range of a disc's radius (cm).
MIN_RADIUS, MAX_RADIUS = 2.0, 10.0
#: Least distance (cm) from a door centre to an obstacle's edge, unless `may_block_door`.
MIN_DOOR_DISTANCE = 15.0
#: Largest |velocity| component and speed (cm/s) an obstacle may have.
MAX_SPEED = 1_000.0
# motion kinds of the kernels' spec
_STATIC, _STRAIGHT, _WAYPOINTS = 0, 1, 2
# spacing (cm) of the points at which a waypoint path is checked
_PATH_STEP = 0.25
# an overlap deeper than this (cm) is one
_OVERLAP_TOL = 1e-9

Fail = Callable[[str, str], Exception]


@dataclass(frozen=True)
class Obstacle:
    """A disc (`radius`) or an axis-aligned box (`size` [w, h]) centred at `center` (cm), static,
    or moving at `velocity` (cm/s, bouncing) or round `waypoints` at `speed` (cm/s)."""

    shape: str
    center: tuple[float, float]
    radius: float = 0.0
    size: tuple[float, float] = (0.0, 0.0)
    velocity: tuple[float, float] | None = None
    waypoints: tuple[tuple[float, float], ...] = ()
    speed: float = 0.0
    may_block_door: bool = False

    def __post_init__(self) -> None:
        # pairs of numbers as tuples of floats (hashable, as in a world file); anything else is
        # left for `problem` to name
        for name in ("center", "size", "velocity"):
            v = _pair(getattr(self, name))
            if v is not None:
                object.__setattr__(self, name, v)
        pts = tuple(_pair(p) for p in self.waypoints) if _is_seq(self.waypoints) else None
        if pts is not None and None not in pts:
            object.__setattr__(self, "waypoints", pts)

    @classmethod
    def disc(
        cls, center: Sequence[float], radius: float, velocity: Sequence[float] | None = None
    ) -> Obstacle:
        """A disc, static or moving in a straight line."""
        v = None if velocity is None else (float(velocity[0]), float(velocity[1]))
        return cls("disc", (float(center[0]), float(center[1])), radius=float(radius), velocity=v)

    @classmethod
    def box(
        cls, center: Sequence[float], size: Sequence[float], velocity: Sequence[float] | None = None
    ) -> Obstacle:
        """An axis-aligned box, static or moving in a straight line."""
        v = None if velocity is None else (float(velocity[0]), float(velocity[1]))
        c, s = (float(center[0]), float(center[1])), (float(size[0]), float(size[1]))
        return cls("box", c, size=s, velocity=v)

    @property
    def kind(self) -> int:
        """0 for a disc, 1 for a box."""
        return SHAPES.index(self.shape)

    @property
    def half(self) -> tuple[float, float]:
        """Half extents (cm): (radius, radius) of a disc, half the size of a box."""
        if self.shape == "disc":
            return self.radius, self.radius
        return self.size[0] / 2, self.size[1] / 2

    @property
    def moving(self) -> bool:
        """Whether it moves."""
        return bool(self.waypoints) or (self.velocity is not None and any(self.velocity))

    def problem(self) -> tuple[str, str] | None:
        """The first bad field on its own, as (field, message), or None."""
        if self.shape not in SHAPES:
            return "shape", f"expected 'disc' or 'box', got {self.shape!r}"
        for name in ("center", "size", "velocity"):
            v = getattr(self, name)
            if not (isinstance(v, tuple) and len(v) == 2) and (name != "velocity" or v is not None):
                return name, f"expected [x, y] (two numbers), got {v!r}"
        if not isinstance(self.waypoints, tuple) or not all(
            isinstance(p, tuple) and len(p) == 2 for p in self.waypoints
        ):
            return "waypoints", "expected a list of [x, y] points"
        if not all(
            isinstance(v, int | float) and not isinstance(v, bool)
            for v in (self.radius, self.speed)
        ):
            return "radius", "radius and speed must be numbers"
        nums = [*self.center, self.radius, *self.size, self.speed]
        nums += [*(self.velocity or ())] + [c for p in self.waypoints for c in p]
        if not all(math.isfinite(v) for v in nums):
            return "center", "every number must be finite"
        if self.shape == "disc" and not MIN_RADIUS <= self.radius <= MAX_RADIUS:
            return "radius", f"must be {MIN_RADIUS:g} to {MAX_RADIUS:g} cm, got {self.radius:g}"
        if self.shape == "box" and not min(self.size) > 0:
            return "size", f"width and height must be positive, got {list(self.size)}"
        if self.velocity is not None and self.waypoints:
            return "velocity", "give velocity or waypoints, not both"
        if self.velocity is not None and max(map(abs, self.velocity)) > MAX_SPEED:
            return "velocity", f"at most {MAX_SPEED:g} cm/s, got {list(self.velocity)}"
        if self.waypoints:
            if len(self.waypoints) < 2:
                return "waypoints", "need at least 2 points to go round"
            if not 0 < self.speed <= MAX_SPEED:
                return "speed", f"with waypoints, must be in (0, {MAX_SPEED:g}] cm/s"
        elif self.speed != 0:
            return "speed", "only with waypoints (a straight mover's speed is its velocity)"
        return None

    def path(self) -> np.ndarray:
        """The points it passes in order, (n, 2): start, the waypoints, the first one again."""
        pts = [self.center, *self.waypoints] + ([self.waypoints[0]] if self.waypoints else [])
        return np.array(pts, dtype=np.float64).reshape(-1, 2)


def _is_seq(v: object) -> bool:
    return isinstance(v, list | tuple | np.ndarray)


def _pair(v: object) -> tuple[float, float] | None:
    """(x, y) as floats if v is a sequence of two real numbers, else None."""
    if not _is_seq(v) or len(v) != 2:
        return None
    try:
        if any(isinstance(x, bool | str) for x in v):
            return None
        return float(v[0]), float(v[1])
    except (TypeError, ValueError):
        return None


def check_obstacles(world: World, obstacles: Sequence[Obstacle], fail: Fail) -> None:
    """Raise fail(field, message) for the first obstacle that is bad on its own, overlaps a wall
    (a waypoint path anywhere), lies outside every room, comes within `MIN_DOOR_DISTANCE` of a door
    centre (unless it `may_block_door`; a waypoint path anywhere), or moves from a place where it
    overlaps another obstacle; fields are named obstacles[i]."""
    segs = world.segments
    for i, o in enumerate(obstacles):
        where = f"obstacles[{i}]"
        bad = o.problem()
        if bad is not None:
            raise fail(f"{where}.{bad[0]}", bad[1])
        kind, (hx, hy) = o.kind, o.half
        pts = _densify(o.path())
        n, s = _first_wall_overlap(kind, hx, hy, pts, segs, _OVERLAP_TOL)
        if n >= 0:
            x, y = pts[n]
            what = "" if n == 0 else f" on its path at ({x:g}, {y:g})"
            raise fail(
                f"{where}.{'center' if n == 0 else 'waypoints'}",
                f"the {o.shape} overlaps the wall ({segs[s, 0]:g}, {segs[s, 1]:g}) - "
                f"({segs[s, 2]:g}, {segs[s, 3]:g}){what}",
            )
        if world.locate(np.array(o.center)) == 0:
            raise fail(f"{where}.center", f"({o.center[0]:g}, {o.center[1]:g}) is in no room")
        if not o.may_block_door:
            _check_doors(world, o, pts if o.waypoints else pts[:1], where, fail)
    for i, o in enumerate(obstacles):
        if not o.moving:
            continue
        for j, p in enumerate(obstacles):
            if j != i and _depth(o, o.center, p, p.center) > _OVERLAP_TOL:
                raise fail(
                    f"obstacles[{i}].center",
                    f"a moving obstacle must start clear of the others; it overlaps obstacles[{j}]",
                )


@nb.njit(cache=True, nogil=True)
def _first_wall_overlap(kind, hx, hy, pts, segs, tol):  # noqa: ANN001, ANN202
    """The first of pts (N, 2) at which the shape overlaps one of segs (S, 4) deeper than tol:
    (point index, segment index), or (-1, -1)."""
    for n in range(pts.shape[0]):
        for s in range(segs.shape[0]):
            if shape_segment_depth(kind, pts[n, 0], pts[n, 1], hx, hy, segs[s])[0] > tol:
                return n, s
    return -1, -1


def _check_doors(world: World, o: Obstacle, pts: np.ndarray, where: str, fail: Fail) -> None:
    """Fail if the obstacle at any of pts (N, 2) comes within MIN_DOOR_DISTANCE of a door centre."""
    (hx, hy), r = o.half, MIN_DOOR_DISTANCE
    for d in world.doors:
        dx, dy = np.abs(pts[:, 0] - d.center[0]), np.abs(pts[:, 1] - d.center[1])
        if o.shape == "disc":
            gap = np.hypot(dx, dy) - hx
        else:
            gap = np.hypot(np.maximum(dx - hx, 0.0), np.maximum(dy - hy, 0.0))
        near = np.flatnonzero(gap < r)
        if near.size:
            n = int(near[0])
            what = "its place" if n == 0 else f"its path at ({pts[n, 0]:g}, {pts[n, 1]:g})"
            raise fail(
                f"{where}.{'center' if n == 0 else 'waypoints'}",
                f"{what} is within {r:g} cm of the doorway at ({d.center[0]:g}, "
                f"{d.center[1]:g}) between rooms {d.rooms[0]} and {d.rooms[1]} (set "
                "may_block_door = true to allow it)",
            )


def _depth(a: Obstacle, pa: Sequence[float], b: Obstacle, pb: Sequence[float]) -> float:
    return shape_depth(a.kind, pa[0], pa[1], *a.half, b.kind, pb[0], pb[1], *b.half)[0]


def _densify(path: np.ndarray) -> np.ndarray:
    """The path's vertices and points at most `_PATH_STEP` apart between them, (n, 2)."""
    out = [path[:1]]
    for p, q in zip(path[:-1], path[1:], strict=True):
        n = max(1, math.ceil(float(np.hypot(*(q - p))) / _PATH_STEP))
        out.append(p + (q - p) * (np.arange(1, n + 1) / n)[:, None])
    return np.concatenate(out)


def obstacle_arrays(obstacles: Sequence[Obstacle]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The kernels' arrays: spec (K, 7) [kind, hx, hy, motion, speed, first, end waypoint],
    waypoints (P, 2), and the initial state (K, 4) [x, y, vx, vy]."""
    spec = np.zeros((len(obstacles), 7))
    init = np.zeros((len(obstacles), 4))
    wps: list[tuple[float, float]] = []
    for k, o in enumerate(obstacles):
        hx, hy = o.half
        motion = _WAYPOINTS if o.waypoints else _STRAIGHT if o.moving else _STATIC
        spec[k] = (o.kind, hx, hy, motion, o.speed, len(wps), len(wps) + len(o.waypoints))
        init[k, :2] = o.center
        if o.waypoints:
            init[k, 2:] = _heading(o.center, o.waypoints[0], o.speed)
        elif o.velocity is not None:
            init[k, 2:] = o.velocity
        wps.extend(o.waypoints)
    return spec, np.array(wps, dtype=np.float64).reshape(-1, 2), init


def _heading(p: Sequence[float], q: Sequence[float], speed: float) -> tuple[float, float]:
    d = math.hypot(q[0] - p[0], q[1] - p[1])
    return (0.0, 0.0) if d == 0 else ((q[0] - p[0]) / d * speed, (q[1] - p[1]) / d * speed)


@nb.njit(cache=True, nogil=True)
def advance_obstacles(st, nxt, spec, wps, segs, dt):  # noqa: ANN001, ANN201
    """Move one world copy's obstacles st (K, 4) [x, y, vx, vy] on by dt in place; nxt (K,) the
    index of each one's next waypoint (in its own loop)."""
    for k in range(st.shape[0]):
        motion = spec[k, 3]
        if motion == _WAYPOINTS:
            _follow(st, nxt, k, spec, wps, dt)
        elif motion == _STRAIGHT:
            _bounce(st, k, spec, segs, dt)


@nb.njit(cache=True, nogil=True)
def _follow(st, nxt, k, spec, wps, dt):  # noqa: ANN001, ANN202
    """Obstacle k goes speed * dt along its loop of waypoints."""
    speed, start, n = spec[k, 4], int(spec[k, 5]), int(spec[k, 6] - spec[k, 5])
    left = speed * dt
    x, y = st[k, 0], st[k, 1]
    for _ in range(n + 1):
        tx, ty = wps[start + nxt[k], 0], wps[start + nxt[k], 1]
        d = math.hypot(tx - x, ty - y)
        if d > left:
            x += (tx - x) * left / d
            y += (ty - y) * left / d
            break
        x, y, left = tx, ty, left - d
        nxt[k] = (nxt[k] + 1) % n
    tx, ty = wps[start + nxt[k], 0], wps[start + nxt[k], 1]
    d = math.hypot(tx - x, ty - y)
    st[k, 0], st[k, 1] = x, y
    if d > 0.0:
        st[k, 2], st[k, 3] = (tx - x) / d * speed, (ty - y) / d * speed


@nb.njit(cache=True, nogil=True)
def _bounce(st, k, spec, segs, dt):  # noqa: ANN001, ANN202
    """Obstacle k moves on in a straight line unless that takes it into a wall or another
    obstacle (or deeper in): then it stays and its velocity is reflected about the contact."""
    x, y, vx, vy = st[k, 0], st[k, 1], st[k, 2], st[k, 3]
    px, py = x + vx * dt, y + vy * dt
    kind, hx, hy = int(spec[k, 0]), spec[k, 1], spec[k, 2]
    worst, nx, ny = 0.0, 0.0, 0.0
    for s in range(segs.shape[0]):
        if (
            max(segs[s, 0], segs[s, 2]) < px - hx
            or min(segs[s, 0], segs[s, 2]) > px + hx
            or max(segs[s, 1], segs[s, 3]) < py - hy
            or min(segs[s, 1], segs[s, 3]) > py + hy
        ):
            continue
        d1, ax, ay = shape_segment_depth(kind, px, py, hx, hy, segs[s])
        if d1 > worst and d1 > max(0.0, shape_segment_depth(kind, x, y, hx, hy, segs[s])[0]):
            worst, nx, ny = d1, ax, ay
    for j in range(st.shape[0]):
        if j == k:
            continue
        kj, jx, jy = int(spec[j, 0]), spec[j, 1], spec[j, 2]
        if abs(px - st[j, 0]) >= hx + jx or abs(py - st[j, 1]) >= hy + jy:
            continue
        d1, ax, ay = shape_depth(kind, px, py, hx, hy, kj, st[j, 0], st[j, 1], jx, jy)
        if d1 > worst:
            d0 = shape_depth(kind, x, y, hx, hy, kj, st[j, 0], st[j, 1], jx, jy)[0]
            if d1 > max(0.0, d0):
                worst, nx, ny = d1, ax, ay
    if worst > 0.0:
        dot = vx * nx + vy * ny
        if dot < 0.0:
            st[k, 2], st[k, 3] = vx - 2.0 * dot * nx, vy - 2.0 * dot * ny
        else:
            st[k, 2], st[k, 3] = -vx, -vy
    else:
        st[k, 0], st[k, 1] = px, py


@nb.njit(cache=True, nogil=True)
def obstacle_clearance(pts, spec, st):  # noqa: ANN001, ANN201
    """Distance from each point pts (N, 2) to the nearest obstacle's edge (negative inside), for
    obstacles spec (K, 7) at st (K, >= 2); inf where K = 0."""
    out = np.full(pts.shape[0], np.inf)
    for n in range(pts.shape[0]):
        for k in range(spec.shape[0]):
            depth = shape_depth(
                0,
                pts[n, 0],
                pts[n, 1],
                0.0,
                0.0,
                int(spec[k, 0]),
                st[k, 0],
                st[k, 1],
                spec[k, 1],
                spec[k, 2],
            )[0]
            out[n] = min(out[n], -depth)
    return out


def random_discs(
    world: World,
    rng: np.random.Generator,
    per_room: int,
    *,
    speed: float = 0.0,
    radius: tuple[float, float] = (3.0, 6.0),
    avoid: np.ndarray | None = None,
    clearance: float = 15.0,
    gap: float = 12.0,
    rooms: Sequence[int] | None = None,
) -> list[Obstacle]:
    """`per_room` discs in each room (ids `rooms`, default all), radii uniform in `radius`,
    static, or moving in a uniform random direction at `speed` cm/s; each disc `gap` cm clear of
    the walls, the world's obstacles and the other discs (a robot fits between), the doorways'
    `MIN_DOOR_DISTANCE`, and `clearance` cm clear of the centres of poses `avoid` (N, 2 or 3)."""
    lo_r, hi_r = float(radius[0]), float(radius[1])
    if not (MIN_RADIUS <= lo_r <= hi_r <= MAX_RADIUS):
        raise ConfigError(f"radius: need {MIN_RADIUS:g} <= low <= high <= {MAX_RADIUS:g} cm")
    if not (isinstance(per_room, int) and per_room >= 0):
        raise ConfigError(f"per_room: must be an integer >= 0, got {per_room!r}")
    if not (math.isfinite(speed) and 0 <= speed <= MAX_SPEED):
        raise ConfigError(f"speed: must be in [0, {MAX_SPEED:g}] cm/s, got {speed!r}")
    keep = np.zeros((0, 2)) if avoid is None else np.asarray(avoid, dtype=float)[:, :2]
    doors = np.array([d.center for d in world.doors], dtype=float).reshape(-1, 2)
    placed: list[Obstacle] = list(world.obstacles)
    out: list[Obstacle] = []
    for rid in world.room_ids if rooms is None else rooms:
        poly = world.room(int(rid)).polygon
        lo, hi = poly.min(0), poly.max(0)
        for n in range(per_room):
            for _ in range(200):
                p = rng.uniform(lo, hi, size=(64, 2))
                r = rng.uniform(lo_r, hi_r, size=64)
                ok = world.locate(p) == rid
                ok &= min_distance_to_segments(p, world.segments) >= r + gap
                ok &= _min_dist(p, doors) >= r + MIN_DOOR_DISTANCE
                ok &= _min_dist(p, keep) >= r + clearance
                for o in placed:
                    ok &= _gap_to(o, p, r) >= gap
                if ok.any():
                    k = int(np.argmax(ok))
                    a = rng.uniform(-math.pi, math.pi)
                    v = (speed * math.cos(a), speed * math.sin(a)) if speed > 0 else None
                    disc = Obstacle.disc(p[k], r[k], v)
                    out.append(disc)
                    placed.append(disc)
                    break
            else:
                raise ConfigError(f"room {rid}: no free place for disc {n + 1} of {per_room}")
    return out


def _min_dist(p: np.ndarray, q: np.ndarray) -> np.ndarray:
    """Distance from each point p (N, 2) to the nearest of q (M, 2); inf where M = 0."""
    if len(q) == 0:
        return np.full(len(p), np.inf)
    return np.min(np.hypot(p[:, None, 0] - q[None, :, 0], p[:, None, 1] - q[None, :, 1]), axis=1)


def _gap_to(o: Obstacle, p: np.ndarray, r: np.ndarray) -> np.ndarray:
    """Gap between obstacle `o` (at its centre) and discs at p (N, 2) of radii r (N,)."""
    return np.array(
        [
            -shape_depth(0, x, y, rk, rk, o.kind, *o.center, *o.half)[0]
            for (x, y), rk in zip(p, r, strict=True)
        ]
    )


__all__ = [
    "MAX_RADIUS",
    "MIN_DOOR_DISTANCE",
    "MIN_RADIUS",
    "SHAPES",
    "Obstacle",
    "advance_obstacles",
    "check_obstacles",
    "obstacle_arrays",
    "obstacle_clearance",
    "random_discs",
]
