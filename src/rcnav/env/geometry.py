"""Compiled 2-D geometry kernels: points in polygons, distances to segments, ray casts."""

from __future__ import annotations

import numba as nb
import numpy as np

_NOCACHE = False  # set True to debug without the on-disk cache
_jit = nb.njit(cache=not _NOCACHE, fastmath=False, nogil=True)


@_jit
def point_in_polygon(x: float, y: float, verts: np.ndarray, start: int, stop: int) -> bool:
    """Crossing-number test of (x, y) against polygon verts[start:stop] (V, 2)."""
    inside = False
    n = stop - start
    j = stop - 1
    for k in range(n):
        i = start + k
        xi, yi = verts[i, 0], verts[i, 1]
        xj, yj = verts[j, 0], verts[j, 1]
        if (yi > y) != (yj > y):
            xc = xi + (y - yi) * (xj - xi) / (yj - yi)
            if x < xc:
                inside = not inside
        j = i
    return inside


@_jit
def locate_point(x: float, y: float, verts: np.ndarray, offsets: np.ndarray) -> int:
    """Index of the first polygon containing (x, y), or -1."""
    for r in range(offsets.shape[0] - 1):
        if point_in_polygon(x, y, verts, offsets[r], offsets[r + 1]):
            return r
    return -1


@_jit
def locate_points(pts: np.ndarray, verts: np.ndarray, offsets: np.ndarray) -> np.ndarray:
    """Polygon index of each point, (N, 2) -> (N,) int64, -1 outside all."""
    out = np.empty(pts.shape[0], dtype=np.int64)
    for k in range(pts.shape[0]):
        out[k] = locate_point(pts[k, 0], pts[k, 1], verts, offsets)
    return out


@_jit
def count_containing(
    pts: np.ndarray, verts: np.ndarray, offsets: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """How many polygons contain each point, and the first two of them, (N,) each."""
    n = pts.shape[0]
    counts = np.zeros(n, dtype=np.int64)
    first = np.full(n, -1, dtype=np.int64)
    second = np.full(n, -1, dtype=np.int64)
    for k in range(n):
        for r in range(offsets.shape[0] - 1):
            if point_in_polygon(pts[k, 0], pts[k, 1], verts, offsets[r], offsets[r + 1]):
                if counts[k] == 0:
                    first[k] = r
                elif counts[k] == 1:
                    second[k] = r
                counts[k] += 1
    return counts, first, second


@_jit
def closest_on_segment(x: float, y: float, seg: np.ndarray) -> tuple[float, float]:
    """Closest point to (x, y) on segment [x0, y0, x1, y1]."""
    ax, ay, bx, by = seg[0], seg[1], seg[2], seg[3]
    dx, dy = bx - ax, by - ay
    den = dx * dx + dy * dy
    t = 0.0
    if den > 0.0:
        t = ((x - ax) * dx + (y - ay) * dy) / den
        t = min(1.0, max(0.0, t))
    return ax + t * dx, ay + t * dy


@_jit
def min_distance_to_segments(pts: np.ndarray, segs: np.ndarray) -> np.ndarray:
    """Distance from each point to the nearest segment, (N, 2), (S, 4) -> (N,)."""
    out = np.empty(pts.shape[0])
    for k in range(pts.shape[0]):
        best = np.inf
        for s in range(segs.shape[0]):
            cx, cy = closest_on_segment(pts[k, 0], pts[k, 1], segs[s])
            d = np.hypot(pts[k, 0] - cx, pts[k, 1] - cy)
            best = min(best, d)
        out[k] = best
    return out


@_jit
def ray_distance(
    x: float,
    y: float,
    dx: float,
    dy: float,
    segs: np.ndarray,
    idx: np.ndarray,
    n: int,
    t_max: float,
) -> float:
    """Distance along the unit ray (x, y) + t (dx, dy) to the first of segs[idx[:n]] (<= t_max)."""
    best = t_max
    for k in range(n):
        s = idx[k]
        ax, ay = segs[s, 0], segs[s, 1]
        ex, ey = segs[s, 2] - ax, segs[s, 3] - ay
        den = dx * ey - dy * ex
        if den == 0.0:
            continue
        wx, wy = ax - x, ay - y
        t = (wx * ey - wy * ex) / den
        if t < 0.0 or t >= best:
            continue
        u = (wx * dy - wy * dx) / den
        if 0.0 <= u <= 1.0:
            best = t
    return best


@_jit
def segments_within(x: float, y: float, segs: np.ndarray, reach: float, idx: np.ndarray) -> int:
    """Write into idx the indices of segments closer than `reach` to (x, y); returns how many."""
    n = 0
    for s in range(segs.shape[0]):
        cx, cy = closest_on_segment(x, y, segs[s])
        if (x - cx) ** 2 + (y - cy) ** 2 < reach * reach:
            idx[n] = s
            n += 1
    return n
