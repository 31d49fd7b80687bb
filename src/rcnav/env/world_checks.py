"""A world's geometry as a whole, checked once its fields are read: rooms that tile the free
space without overlaps, doors on both rooms' boundaries and clear of the walls, walls that part
the rooms as the doors say, and a connected door graph."""

from __future__ import annotations

from collections.abc import Callable
from typing import TYPE_CHECKING

import numpy as np
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import connected_components

from rcnav.errors import WorldError

if TYPE_CHECKING:
    from rcnav.env.world import World

#: (field, message) -> the error naming the file and the field
Fail = Callable[[str, str], WorldError]
#: Smallest distance (cm) from a door centre to any wall: the robot (radius 5 cm) must fit through.
MIN_DOOR_CLEARANCE = 6.0
_ON_BOUNDARY_TOL = 0.5
_GRID_STEP = 1.0
# the coarser grid of the walls' check (`_validate_walls`), and the smallest part of a room it
# reports as cut off (cm^2; less than a robot fits in)
_WALL_GRID_STEP = 2.0
_MIN_PART_AREA = 100.0
# most sample points of the coverage check's grid (`_validate_geometry`): larger worlds get a
# coarser grid than `_GRID_STEP`
_MAX_GRID_POINTS = 2_000_000


def _point_segment_distance(p: np.ndarray, segs: np.ndarray) -> np.ndarray:
    """Distances from point p (2,) to each segment (S, 4)."""
    a, b = segs[:, :2], segs[:, 2:]
    ab = b - a
    denom = np.maximum((ab**2).sum(1), 1e-300)
    t = np.clip(((p - a) * ab).sum(1) / denom, 0.0, 1.0)
    return np.hypot(*(a + t[:, None] * ab - p).T)


def _polygon_edges(poly: np.ndarray) -> np.ndarray:
    return np.hstack([poly, np.roll(poly, -1, axis=0)])


def check_geometry(world: World, fail: Fail) -> None:
    """Coverage, overlaps, doors on both boundaries and clear of walls, connected door graph."""
    by_id = {room.id: k for k, room in enumerate(world.rooms)}
    for i, d in enumerate(world.doors):
        c = np.array(d.center)
        for rid in d.rooms:
            dist = _point_segment_distance(c, _polygon_edges(world.rooms[by_id[rid]].polygon)).min()
            if dist > _ON_BOUNDARY_TOL:
                raise fail(
                    f"doors[{i}].center",
                    f"({c[0]:g}, {c[1]:g}) is not on the boundary of room {rid} "
                    f"({dist:.2f} cm away)",
                )
        clearance = _point_segment_distance(c, world.segments).min()
        if clearance < MIN_DOOR_CLEARANCE:
            raise fail(
                f"doors[{i}].center",
                f"({c[0]:g}, {c[1]:g}) is {clearance:.1f} cm from a wall; the robot needs "
                f">= {MIN_DOOR_CLEARANCE:g} cm",
            )

    # Sample the world on a grid of cell centres; skip samples on or near a room edge.
    w, h = world.size
    step = max(_GRID_STEP, float(np.sqrt(w * h / _MAX_GRID_POINTS)))
    xs = np.arange(step / 2, w, step) + 0.013
    ys = np.arange(step / 2, h, step) + 0.017
    gx, gy = np.meshgrid(xs[xs < w], ys[ys < h])
    pts = np.column_stack([gx.ravel(), gy.ravel()])
    from rcnav.env.geometry import count_containing, min_distance_to_segments

    verts, offsets = world.polygon_arrays
    edges = np.concatenate([_polygon_edges(room.polygon) for room in world.rooms])
    near = min_distance_to_segments(pts, np.ascontiguousarray(edges)) < 0.05
    counts, first, second = count_containing(pts, verts, offsets)
    over = np.flatnonzero((counts > 1) & ~near)
    if over.size:
        k = over[0]
        a, b = world.rooms[first[k]].id, world.rooms[second[k]].id
        j = [room.id for room in world.rooms].index(b)
        raise fail(
            f"rooms[{j}].polygon",
            f"room {b} overlaps room {a} near ({pts[k, 0]:.1f}, {pts[k, 1]:.1f})",
        )
    gap = np.flatnonzero((counts == 0) & ~near)
    if gap.size:
        k = gap[0]
        raise fail(
            "rooms",
            f"rooms do not cover the free space: ({pts[k, 0]:.1f}, {pts[k, 1]:.1f}) is in no room",
        )

    n_comp, _ = connected_components(csr_matrix(world.adjacency.astype(float)), directed=False)
    if n_comp > 1:
        raise fail("doors", f"the door graph is not connected ({n_comp} separate groups of rooms)")
    _validate_walls(world, fail)


def _validate_walls(world: World, fail: Fail) -> None:
    """The walls part the rooms as the doors say: no room cut in two, and no two rooms open onto
    each other where no door joins them (checked on a grid of cell centres and the straight
    links between neighbouring cells that no wall crosses)."""
    w, h = world.size
    step = max(_WALL_GRID_STEP, max(w, h) / 1000)
    xs = np.arange(step / 2, w, step) + 0.011
    ys = np.arange(step / 2, h, step) + 0.019
    gx, gy = np.meshgrid(xs, ys)
    room = world.locate(np.stack([gx, gy], axis=-1))
    ny, nx = room.shape
    idx = np.arange(ny * nx).reshape(ny, nx)
    links = np.concatenate(
        [
            np.column_stack([idx[:, :-1].ravel(), idx[:, 1:].ravel()]),
            np.column_stack([idx[:-1].ravel(), idx[1:].ravel()]),
        ]
    )
    pts = np.column_stack([gx.ravel(), gy.ravel()])
    rid = room.ravel()
    a, b = links[:, 0], links[:, 1]
    open_ = (rid[a] > 0) & (rid[b] > 0) & ~_blocked_links(xs, ys, world.segments)
    # rooms that open onto each other without a door
    cross = open_ & (rid[a] != rid[b])
    if cross.any():
        pairs = np.unique(np.sort(np.column_stack([rid[a][cross], rid[b][cross]]), axis=1), axis=0)
        doors = {frozenset(d.rooms) for d in world.doors}
        for p, q in pairs:
            if frozenset((int(p), int(q))) not in doors:
                k = np.flatnonzero(cross & (np.minimum(rid[a], rid[b]) == p))[0]
                x, y = (pts[a[k]] + pts[b[k]]) / 2
                raise fail(
                    "walls",
                    f"rooms {p} and {q} open onto each other near ({x:.1f}, {y:.1f}) with no "
                    "wall between them, but no door joins them",
                )
    # each room one piece
    inside = open_ & (rid[a] == rid[b])
    g = csr_matrix((np.ones(int(inside.sum())), (a[inside], b[inside])), shape=(ny * nx,) * 2)
    _, label = connected_components(g, directed=False)
    for room_obj in world.rooms:
        cells = np.flatnonzero(rid == room_obj.id)
        parts, counts = np.unique(label[cells], return_counts=True)
        big = parts[counts * step * step >= _MIN_PART_AREA]
        if len(big) > 1:
            k = cells[label[cells] == big[np.argmin(counts[np.isin(parts, big)])]][0]
            raise fail(
                "walls",
                f"walls cut room {room_obj.id} into {len(big)} parts (one of them near "
                f"({pts[k, 0]:.1f}, {pts[k, 1]:.1f})); a room must be one open space (robots "
                "are placed at random in it; a closed obstacle's inside counts as a part)",
            )


def _blocked_links(xs: np.ndarray, ys: np.ndarray, segs: np.ndarray) -> np.ndarray:
    """Whether each link between neighbouring points of the grid (xs, ys) touches or crosses any
    of segs (S, 4): the links along rows (ny, nx - 1), then those along columns (ny - 1, nx),
    raveled; each segment is checked against the links within a cell of its bounding box only."""
    ny, nx = len(ys), len(xs)
    rows = np.zeros((ny, max(nx - 1, 0)), dtype=bool)
    cols = np.zeros((max(ny - 1, 0), nx), dtype=bool)
    for x1, y1, x2, y2 in segs:
        c0 = max(int(np.searchsorted(xs, min(x1, x2))) - 2, 0)
        c1 = min(int(np.searchsorted(xs, max(x1, x2))) + 2, nx)
        r0 = max(int(np.searchsorted(ys, min(y1, y2))) - 2, 0)
        r1 = min(int(np.searchsorted(ys, max(y1, y2))) + 2, ny)
        gx, gy = np.meshgrid(xs[c0:c1], ys[r0:r1])
        seg = (x1, y1, x2, y2)
        rows[r0:r1, c0 : c1 - 1] |= _touches(gx[:, :-1], gy[:, :-1], gx[:, 1:], gy[:, 1:], seg)
        cols[r0 : r1 - 1, c0:c1] |= _touches(gx[:-1], gy[:-1], gx[1:], gy[1:], seg)
    return np.concatenate([rows.ravel(), cols.ravel()])


def _touches(px, py, qx, qy, seg: tuple[float, float, float, float]) -> np.ndarray:
    """Whether each segment p -> q (arrays of one shape) touches or crosses `seg`."""
    x1, y1, x2, y2 = seg

    def orient(ax, ay, bx, by, cx, cy):
        return np.sign((bx - ax) * (cy - ay) - (by - ay) * (cx - ax))

    d1 = orient(x1, y1, x2, y2, px, py)
    d2 = orient(x1, y1, x2, y2, qx, qy)
    d3 = orient(px, py, qx, qy, x1, y1)
    d4 = orient(px, py, qx, qy, x2, y2)
    return (d1 * d2 <= 0) & (d3 * d4 <= 0)
