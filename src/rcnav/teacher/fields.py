"""The supervisor's steering fields: unit descent directions of geodesic distance fields on a grid.

One field per (room, next room) doorway, towards a point `door_depth` beyond the door in the next
room, and `interior_points` fields per goal room (of `goal_set`), towards points inside it; each is
the shortest-path distance over the grid cells of its rooms clear of the walls (costlier near
them), smoothed. `rcnav.teacher.supervisor` steers along them and re-exports `SteeringFields` and
`build_fields`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numba
import numpy as np
from scipy.ndimage import gaussian_filter
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import dijkstra

from rcnav.env.geometry import min_distance_to_segments
from rcnav.env.simulator import SimParams
from rcnav.env.task import goal_choices

if TYPE_CHECKING:
    from rcnav.teacher.supervisor import SupervisorConfig


@dataclass(frozen=True, eq=False)
class SteeringFields:
    """Unit descent directions of geodesic distance fields on a grid: dirs (F, ny, nx, 2)."""

    dirs: np.ndarray
    grid: float
    door_field: np.ndarray  # (R, R) field index for current index -> next index, -1 if no door
    interior_field: np.ndarray  # (R, K) field indices of interior targets of each room, -1 if none
    interior_xy: np.ndarray  # (R, K, 2) the interior target points

    def direction(self, field: np.ndarray, xy: np.ndarray) -> np.ndarray:
        """Bilinearly interpolated unit direction of field (B,) at points (B, 2) -> (B, 2)."""
        xy = np.asarray(xy, dtype=np.float64)
        out = np.empty((len(xy), 2))
        _directions(self.dirs, self.grid, np.asarray(field, dtype=np.int64), xy, out)
        return out


@numba.njit(cache=True, nogil=True)
def _direction(dirs: np.ndarray, grid: float, f: int, x: float, y: float) -> tuple[float, float]:
    """Unit direction of field f at (x, y): bilinear in the grid cells, then normalized."""
    ny, nx = dirs.shape[1], dirs.shape[2]
    gx = min(max(x / grid - 0.5, 0.0), nx - 1.000001)
    gy = min(max(y / grid - 0.5, 0.0), ny - 1.000001)
    i0, j0 = int(gy), int(gx)
    i1, j1 = min(i0 + 1, ny - 1), min(j0 + 1, nx - 1)
    fy, fx = gy - i0, gx - j0
    vx = _bilinear(dirs[f, :, :, 0], i0, j0, i1, j1, fx, fy)
    vy = _bilinear(dirs[f, :, :, 1], i0, j0, i1, j1, fx, fy)
    n = max(math.hypot(vx, vy), 1e-9)
    return vx / n, vy / n


@numba.njit(cache=True, nogil=True)
def _bilinear(a: np.ndarray, i0: int, j0: int, i1: int, j1: int, fx: float, fy: float) -> float:
    return (
        a[i0, j0] * (1 - fx) * (1 - fy)
        + a[i0, j1] * fx * (1 - fy)
        + a[i1, j0] * (1 - fx) * fy
        + a[i1, j1] * fx * fy
    )


@numba.njit(cache=True, nogil=True)
def _directions(
    dirs: np.ndarray, grid: float, field: np.ndarray, xy: np.ndarray, out: np.ndarray
) -> None:
    for b in range(len(field)):
        out[b, 0], out[b, 1] = _direction(dirs, grid, field[b], xy[b, 0], xy[b, 1])


def _door_normal(params: SimParams, door_center: np.ndarray, into_room: int) -> np.ndarray:
    """Unit normal of the doorway at door_center pointing into room `into_room`."""
    world = params.world
    best, normal = np.inf, None
    for room in world.rooms:
        poly = room.polygon
        for a, b in zip(poly, np.roll(poly, -1, axis=0), strict=True):
            e = b - a
            t = np.clip(np.dot(door_center - a, e) / np.dot(e, e), 0, 1)
            d = np.linalg.norm(a + t * e - door_center)
            if d < best - 1e-9:
                best, normal = d, np.array([-e[1], e[0]]) / np.linalg.norm(e)
    probe = door_center + 2.0 * normal
    if world.locate(probe[None])[0] != into_room:
        normal = -normal
    return normal


def build_fields(
    params: SimParams, config: SupervisorConfig, rng: np.random.Generator
) -> SteeringFields:
    """Geodesic steering fields for every (room, next room) doorway and room-interior targets."""
    world, g = params.world, config.grid
    nx, ny = int(math.ceil(world.size[0] / g)), int(math.ceil(world.size[1] / g))
    xs, ys = (np.arange(nx) + 0.5) * g, (np.arange(ny) + 0.5) * g
    cx, cy = np.meshgrid(xs, ys)
    cells = np.column_stack([cx.ravel(), cy.ravel()])
    wall_d = min_distance_to_segments(cells, params.segments)
    room_of = world.room_index(world.locate(cells))
    usable = wall_d >= g * 0.75  # no edge of the 8-neighbour grid can then cross a wall
    reach = params.robot.radius + config.wall_margin
    cost = 1.0 + config.wall_cost * np.clip((reach - wall_d) / config.wall_margin, 0, None) ** 2

    rows, cols, w = [], [], []
    idx = np.arange(nx * ny).reshape(ny, nx)
    for di, dj in ((0, 1), (1, 0), (1, 1), (1, -1)):
        a = idx[max(0, -di) : ny - max(0, di), max(0, -dj) : nx - max(0, dj)]
        b = idx[max(0, di) : ny + min(0, di) or None, max(0, dj) : nx + min(0, dj) or None]
        a, b = a.ravel(), b.ravel()
        ok = usable[a] & usable[b]
        length = g * math.hypot(di, dj)
        rows.append(a[ok])
        cols.append(b[ok])
        w.append(length * 0.5 * (cost[a[ok]] + cost[b[ok]]))
    rows, cols, w = np.concatenate(rows), np.concatenate(cols), np.concatenate(w)

    def field(allowed_rooms: list[int], target: np.ndarray) -> np.ndarray:
        allowed = usable & np.isin(room_of, allowed_rooms)
        keep = allowed[rows] & allowed[cols]
        graph = coo_matrix((w[keep], (rows[keep], cols[keep])), shape=(nx * ny, nx * ny)).tocsr()
        cand = np.flatnonzero(allowed)
        src = cand[np.argmin(((cells[cand] - target) ** 2).sum(1))]
        dist = dijkstra(graph, directed=False, indices=src)
        finite = np.isfinite(dist)
        big = dist[finite].max() + 50.0 * g
        dist = np.where(finite, dist, big).reshape(ny, nx)
        dy_, dx_ = np.gradient(dist, g)
        v = -np.stack([dx_, dy_], axis=-1)
        v = np.stack([gaussian_filter(v[..., k], 1.0, mode="nearest") for k in range(2)], -1)
        return v / np.maximum(np.linalg.norm(v, axis=-1, keepdims=True), 1e-9)

    R, K = world.n_rooms, config.interior_points
    dirs, door_field = [], np.full((R, R), -1, dtype=np.int64)
    for d in world.doors:
        for a, b in (d.rooms, d.rooms[::-1]):
            ia, ib = world.room_index(np.array([a, b]))
            if door_field[ia, ib] >= 0:
                continue
            c = np.array(d.center)
            target = c + config.door_depth * _door_normal(params, c, b)
            door_field[ia, ib] = len(dirs)
            dirs.append(field([ia, ib], target))
    interior_field = np.full((R, K), -1, dtype=np.int64)
    interior_xy = np.zeros((R, K, 2))
    for r in world.room_index(goal_choices(world, config.goal_set)):
        good = cells[(room_of == r) & (wall_d > params.robot.radius + config.interior_clearance)]
        if len(good) == 0:
            good = cells[(room_of == r) & usable]
        if K == 1:  # the room's most open point: a fixed, learnable target
            cand = cells[(room_of == r) & usable]
            pick = cand[[np.argmax(wall_d[(room_of == r) & usable])]]
        else:
            pick = good[rng.choice(len(good), size=K, replace=len(good) < K)]
        for k, p in enumerate(pick):
            interior_field[r, k] = len(dirs)
            interior_xy[r, k] = p
            dirs.append(field([r], p))
    return SteeringFields(
        np.stack(dirs).astype(np.float64), g, door_field, interior_field, interior_xy
    )
