"""Room worlds as TOML files: walls, rooms that tile the free space, doors, and the door graph.

Reading and validating the files is `rcnav.env.world_file`; its public names (`load_world`,
`parse_world`, `builtin_world_path`, `check_world_stamp`, the limits) are importable from here too.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from dataclasses import dataclass, field
from functools import cached_property

import numpy as np
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import shortest_path

from rcnav.env.obstacles import Obstacle, check_obstacles, obstacle_arrays
from rcnav.env.world_checks import MIN_DOOR_CLEARANCE
from rcnav.env.world_file import (
    BUILTIN_WORLDS,
    MAX_COORDINATE,
    MAX_POLYGON_VERTICES,
    MAX_ROOM_ID,
    MAX_SIZE,
    MAX_WORLD_VERTICES,
    builtin_world_path,
    check_world_stamp,
    load_world,
    parse_world,
)
from rcnav.errors import WorldError


@dataclass(frozen=True)
class Room:
    """One room: a unique positive id, a simple polygon (n, 2) in cm, whether it may be a goal."""

    id: int
    polygon: np.ndarray = field(repr=False)
    goal: bool = False


@dataclass(frozen=True)
class Door:
    """A doorway joining two rooms, with a point `center` inside the opening."""

    rooms: tuple[int, int]
    center: tuple[float, float]


@dataclass(frozen=True, eq=False)
class World:
    """A validated world; build it with `load_world` (a name or a path) or `parse_world`, and add
    obstacles with `with_obstacles`."""

    name: str
    size: tuple[float, float]
    walls: tuple[np.ndarray, ...] = field(repr=False)
    rooms: tuple[Room, ...] = field(repr=False)
    doors: tuple[Door, ...] = field(repr=False)
    source: str = ""
    sha256: str = ""
    obstacles: tuple[Obstacle, ...] = field(default=(), repr=False)

    def with_obstacles(self, obstacles: Sequence[Obstacle]) -> World:
        """This world with `obstacles` added to its own, checked as a world file's are (WorldError
        naming the source and obstacles[i], counting its own first). The name, source and sha256
        stay: they name the rooms and doors a model was trained in."""
        every = (*self.obstacles, *obstacles)

        def fail(where: str, msg: str) -> WorldError:
            return WorldError(f"{self.source} (obstacles added): {where}: {msg}")

        for i, o in enumerate(every):
            if not isinstance(o, Obstacle):
                raise fail(f"obstacles[{i}]", f"expected an Obstacle, got {type(o).__name__}")
        world = dataclasses.replace(self, obstacles=every)
        check_obstacles(world, every, fail)
        return world

    @cached_property
    def obstacle_arrays(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The obstacles for kernels: spec (K, 7), waypoints (P, 2), initial state (K, 4)
        (`rcnav.env.obstacles.obstacle_arrays`)."""
        return obstacle_arrays(self.obstacles)

    @cached_property
    def segments(self) -> np.ndarray:
        """All wall segments, the outer boundary included, as (S, 4) rows [x0, y0, x1, y1]."""
        w, h = self.size
        segs = [[0, 0, w, 0], [w, 0, w, h], [w, h, 0, h], [0, h, 0, 0]]
        for pts in self.walls:
            segs.extend(np.hstack([pts[:-1], pts[1:]]).tolist())
        return np.ascontiguousarray(segs, dtype=np.float64)

    @cached_property
    def room_ids(self) -> np.ndarray:
        """Room ids in file order, (R,) int64; room index i has id room_ids[i]."""
        return np.array([r.id for r in self.rooms], dtype=np.int64)

    @cached_property
    def goal_rooms(self) -> np.ndarray:
        """Ids of the rooms that may be navigation starts and goals, (G,) int64."""
        return np.array([r.id for r in self.rooms if r.goal], dtype=np.int64)

    @property
    def n_rooms(self) -> int:
        """Number of rooms R."""
        return len(self.rooms)

    @cached_property
    def index_lut(self) -> np.ndarray:
        """Room id -> index table (max id + 1,), -1 where an id is no room (`room_index`)."""
        lut = np.full(int(self.room_ids.max()) + 1, -1, dtype=np.int64)
        lut[self.room_ids] = np.arange(self.n_rooms)
        return lut

    def room_index(self, room_id: int | np.ndarray) -> np.ndarray:
        """Index (0..R-1) of room ids; -1 for ids that are no room (0 included)."""
        lut = self.index_lut
        ids = np.asarray(room_id, dtype=np.int64)
        valid = (ids >= 0) & (ids < lut.size)
        return np.where(valid, lut[np.where(valid, ids, 0)], -1)

    def room(self, room_id: int) -> Room:
        """The room with this id."""
        for r in self.rooms:
            if r.id == room_id:
                return r
        raise KeyError(f"world {self.name!r} has no room {room_id}")

    @cached_property
    def polygon_arrays(self) -> tuple[np.ndarray, np.ndarray]:
        """Room polygons packed for kernels: vertices (V, 2) and offsets (R + 1,)."""
        verts = np.concatenate([r.polygon for r in self.rooms]).astype(np.float64)
        offsets = np.cumsum([0] + [len(r.polygon) for r in self.rooms]).astype(np.int64)
        return np.ascontiguousarray(verts), offsets

    def locate(self, xy: np.ndarray) -> np.ndarray:
        """Room id of each point, (..., 2) -> (...,) int64; 0 outside every room."""
        from rcnav.env.geometry import locate_points

        verts, offsets = self.polygon_arrays
        pts = np.ascontiguousarray(np.asarray(xy, dtype=np.float64).reshape(-1, 2))
        idx = locate_points(pts, verts, offsets)
        out = np.where(idx >= 0, self.room_ids[np.maximum(idx, 0)], 0)
        return out.reshape(np.shape(xy)[:-1])

    @cached_property
    def adjacency(self) -> np.ndarray:
        """Door graph as an (R, R) boolean matrix over room indices."""
        a = np.zeros((self.n_rooms, self.n_rooms), dtype=bool)
        for d in self.doors:
            i, j = self.room_index(np.array(d.rooms))
            a[i, j] = a[j, i] = True
        return a

    @cached_property
    def hops(self) -> np.ndarray:
        """Shortest-path lengths in doors between room indices, (R, R) int64."""
        dist = shortest_path(csr_matrix(self.adjacency.astype(float)), unweighted=True)
        return dist.astype(np.int64)

    @cached_property
    def next_room(self) -> np.ndarray:
        """Next room id on the planned route, (R, R) indexed [current index, goal index].

        Among the neighbours one door closer to the goal, the smallest id is taken, so the same
        junction and goal always give the same decision; next_room[g, g] is the goal itself.
        """
        nxt = np.zeros((self.n_rooms, self.n_rooms), dtype=np.int64)
        for g in range(self.n_rooms):
            for c in range(self.n_rooms):
                if c == g:
                    nxt[c, g] = self.room_ids[g]
                    continue
                cands = [
                    n
                    for n in np.flatnonzero(self.adjacency[c])
                    if self.hops[n, g] == self.hops[c, g] - 1
                ]
                nxt[c, g] = min(self.room_ids[n] for n in cands)
        return nxt

    def route(self, start: int, goal: int) -> list[int]:
        """The planned sequence of room ids from `start` to `goal` (both included)."""
        path = [start]
        while path[-1] != goal:
            c, g = self.room_index(np.array([path[-1], goal]))
            path.append(int(self.next_room[c, g]))
        return path

    def is_shortest(self, rooms: list[int] | np.ndarray) -> bool:
        """Whether a visited room sequence (no repeats of consecutive ids) is a shortest path."""
        seq = [int(r) for r in rooms]
        if len(seq) < 1:
            return False
        idx = self.room_index(np.array(seq))
        if np.any(idx < 0):
            return False
        for a, b in zip(idx[:-1], idx[1:], strict=True):
            if not self.adjacency[a, b]:
                return False
        return len(seq) - 1 == self.hops[idx[0], idx[-1]]

    def door_between(self, a: int, b: int) -> Door:
        """The door joining rooms a and b (first one in file order)."""
        for d in self.doors:
            if set(d.rooms) == {a, b}:
                return d
        raise KeyError(f"world {self.name!r} has no door between rooms {a} and {b}")

    def path_length(self, rooms: list[int], start_xy: np.ndarray | None = None) -> float:
        """Length (cm) of the polyline start -> door centres along `rooms` -> goal room centroid.

        `start_xy` (2,) defaults to the centroid of the first room.
        """
        first = self.room(rooms[0]).polygon.mean(0) if start_xy is None else start_xy
        pts = [np.asarray(first, dtype=float)]
        for a, b in zip(rooms[:-1], rooms[1:], strict=True):
            pts.append(np.asarray(self.door_between(a, b).center, dtype=float))
        pts.append(self.room(rooms[-1]).polygon.mean(0))
        return float(sum(np.linalg.norm(q - p) for p, q in zip(pts[:-1], pts[1:], strict=True)))

    @cached_property
    def routes(self) -> list[tuple[int, int]]:
        """All (start, goal) pairs of distinct goal rooms."""
        g = self.goal_rooms.tolist()
        return [(a, b) for a in g for b in g if a != b]

    def summary(self) -> str:
        """A one-paragraph description."""
        w, h = self.size
        rooms = ", ".join(
            f"{r.id}{'*' if r.goal else ''} ({polygon_area(r.polygon):.0f} cm2)" for r in self.rooms
        )
        doors = ", ".join(f"{a}-{b}" for a, b in (d.rooms for d in self.doors))
        moving = sum(o.moving for o in self.obstacles)
        obstacles = f", {len(self.obstacles)} obstacles ({moving} moving)" if self.obstacles else ""
        return (
            f"World {self.name!r} ({self.source}): {w:g} x {h:g} cm, {len(self.segments)} wall "
            f"segments, {self.n_rooms} rooms [{rooms}] (* = goal room), {len(self.doors)} doors "
            f"[{doors}], {len(self.routes)} routes between goal rooms, longest shortest path "
            f"{int(self.hops.max())} doors{obstacles}. OK."
        )


def polygon_area(poly: np.ndarray) -> float:
    """Absolute area of a simple polygon (n, 2)."""
    x, y = poly[:, 0], poly[:, 1]
    return 0.5 * abs(float(np.dot(x, np.roll(y, -1)) - np.dot(y, np.roll(x, -1))))


__all__ = [
    "BUILTIN_WORLDS",
    "MAX_COORDINATE",
    "MAX_POLYGON_VERTICES",
    "MAX_ROOM_ID",
    "MAX_SIZE",
    "MAX_WORLD_VERTICES",
    "MIN_DOOR_CLEARANCE",
    "Door",
    "Obstacle",
    "Room",
    "World",
    "builtin_world_path",
    "check_world_stamp",
    "load_world",
    "parse_world",
    "polygon_area",
]
