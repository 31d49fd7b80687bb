"""Compiled 2-D geometry kernels: points in polygons, distances to segments, ray casts."""

from __future__ import annotations

import math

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


# --------------------------------------------------------------------------- discs and boxes
# A shape is (kind, x, y, hx, hy): kind 0 a disc of radius hx, kind 1 an axis-aligned box of
# half-sizes hx, hy, both centred on (x, y). A penetration is (depth, nx, ny): depth > 0 where
# the shapes overlap, and the unit normal (nx, ny) along which the first shape leaves the second.


@_jit
def _norm(x: float, y: float) -> float:
    """sqrt(x^2 + y^2), faster than hypot (for lengths far from overflow)."""
    return math.sqrt(x * x + y * y)


@_jit
def ray_segment(
    x: float, y: float, dx: float, dy: float, ax: float, ay: float, ex: float, ey: float
) -> float:
    """Distance along the unit ray (x, y) + t (dx, dy) to the segment a -> a + e; inf on a miss."""
    den = dx * ey - dy * ex
    if den == 0.0:
        return np.inf
    wx, wy = ax - x, ay - y
    t = (wx * ey - wy * ex) / den
    u = (wx * dy - wy * dx) / den
    if t < 0.0 or u < 0.0 or u > 1.0:
        return np.inf
    return t


@_jit
def ray_shape(
    x: float, y: float, dx: float, dy: float, kind: int, cx: float, cy: float, hx: float, hy: float
) -> float:
    """Distance along the unit ray (x, y) + t (dx, dy) to a disc (exact) or a box (its 4 sides);
    0 from inside, inf on a miss."""
    if kind == 0:
        fx, fy = x - cx, y - cy
        c = fx * fx + fy * fy - hx * hx
        if c <= 0.0:
            return 0.0
        b = fx * dx + fy * dy
        disc = b * b - c
        if b >= 0.0 or disc < 0.0:
            return np.inf
        return -b - math.sqrt(disc)
    if abs(x - cx) <= hx and abs(y - cy) <= hy:
        return 0.0
    x0, y0, x1, y1 = cx - hx, cy - hy, cx + hx, cy + hy
    t = ray_segment(x, y, dx, dy, x0, y0, x1 - x0, 0.0)
    t = min(t, ray_segment(x, y, dx, dy, x1, y0, 0.0, y1 - y0))
    t = min(t, ray_segment(x, y, dx, dy, x1, y1, x0 - x1, 0.0))
    return min(t, ray_segment(x, y, dx, dy, x0, y1, 0.0, y0 - y1))


@_jit
def _axis_depth(lo1: float, hi1: float, lo2: float, hi2: float) -> tuple[float, float]:
    """How far interval 1 must move to clear interval 2, and which way (+-1)."""
    up, down = hi2 - lo1, hi1 - lo2
    if up < down:
        return up, 1.0
    return down, -1.0


@_jit
def shape_segment_depth(
    kind: int, x: float, y: float, hx: float, hy: float, seg: np.ndarray
) -> tuple[float, float, float]:
    """Penetration of a disc or box into the segment [x0, y0, x1, y1]."""
    if kind == 0:
        qx, qy = closest_on_segment(x, y, seg)
        d = _norm(x - qx, y - qy)
        if d > 0.0:
            return hx - d, (x - qx) / d, (y - qy) / d
        ex, ey = seg[2] - seg[0], seg[3] - seg[1]
        n = _norm(ex, ey)
        return hx, -ey / n, ex / n
    # separating axes: x, y and the segment's normal
    depth, nx = _axis_depth(x - hx, x + hx, min(seg[0], seg[2]), max(seg[0], seg[2]))
    ny = 0.0
    dy_, sy = _axis_depth(y - hy, y + hy, min(seg[1], seg[3]), max(seg[1], seg[3]))
    if dy_ < depth:
        depth, nx, ny = dy_, 0.0, sy
    ex, ey = seg[2] - seg[0], seg[3] - seg[1]
    n = _norm(ex, ey)
    ux, uy = -ey / n, ex / n
    rad = hx * abs(ux) + hy * abs(uy)
    off = (x - seg[0]) * ux + (y - seg[1]) * uy
    dn = rad - abs(off)
    if dn < depth:
        s = 1.0 if off >= 0.0 else -1.0
        depth, nx, ny = dn, s * ux, s * uy
    return depth, nx, ny


@_jit
def shape_depth(
    k1: int,
    x1: float,
    y1: float,
    hx1: float,
    hy1: float,
    k2: int,
    x2: float,
    y2: float,
    hx2: float,
    hy2: float,
) -> tuple[float, float, float]:
    """Penetration of shape 1 into shape 2 (discs and boxes)."""
    if k1 == 0 and k2 == 0:
        dx, dy = x1 - x2, y1 - y2
        d = _norm(dx, dy)
        if d > 0.0:
            return hx1 + hx2 - d, dx / d, dy / d
        return hx1 + hx2, 1.0, 0.0
    if k1 == 1 and k2 == 1:
        depth, sx = _axis_depth(x1 - hx1, x1 + hx1, x2 - hx2, x2 + hx2)
        dy_, sy = _axis_depth(y1 - hy1, y1 + hy1, y2 - hy2, y2 + hy2)
        if dy_ < depth:
            return dy_, 0.0, sy
        return depth, sx, 0.0
    # a disc and a box: from the box's closest point to the disc's centre
    flip = 1.0
    if k1 == 1:
        x1, y1, hx1, x2, y2, hx2, hy2 = x2, y2, hx2, x1, y1, hx1, hy1
        flip = -1.0
    qx = min(x2 + hx2, max(x2 - hx2, x1))
    qy = min(y2 + hy2, max(y2 - hy2, y1))
    d = _norm(x1 - qx, y1 - qy)
    if d > 0.0:
        return hx1 - d, flip * (x1 - qx) / d, flip * (y1 - qy) / d
    ex, sx = _axis_depth(x1, x1, x2 - hx2, x2 + hx2)
    ey, sy = _axis_depth(y1, y1, y2 - hy2, y2 + hy2)
    if ey < ex:
        return hx1 + ey, 0.0, flip * sy
    return hx1 + ex, flip * sx, 0.0
