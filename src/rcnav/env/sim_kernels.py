"""The simulator's compiled kernels: a step of every robot (obstacles, kinematics, contacts,
rooms) and the sensors' readings; `rcnav.env.simulator` calls them."""

from __future__ import annotations

import math

import numba as nb
import numpy as np

from rcnav.env.geometry import (
    closest_on_segment,
    locate_point,
    ray_distance,
    ray_shape,
    segments_within,
    shape_depth,
)
from rcnav.env.obstacles import advance_obstacles

_PUSH_ITERS = 4
# what the plain kernels pass for no obstacles and no faults (compile-time constants)
_NO_SPEC = np.zeros((0, 7))
_NO_WAYPOINTS = np.zeros((0, 2))
_NO_FAULTS = np.zeros((0, 2))


@nb.njit(cache=True, nogil=True)
def resolve_contacts(
    x: float,
    y: float,
    segs: np.ndarray,
    radius: float,
    obs: np.ndarray,
    spec: np.ndarray,
    pose: np.ndarray,
    me: int,
    robots: bool,
) -> tuple[float, float, bool, bool]:
    """Push a disc at (x, y) out of every segment, obstacle at obs (K, 4) and (with `robots`)
    other robot at pose (B, 3) but `me`; returns new x, y, touched, still penetrating."""
    touched = False
    others = pose.shape[0] if robots else 0
    for _ in range(_PUSH_ITERS):
        moved = False
        for s in range(segs.shape[0]):
            cx, cy = closest_on_segment(x, y, segs[s])
            dx, dy = x - cx, y - cy
            d = math.hypot(dx, dy)
            if d < radius:
                touched = True
                if d > 1e-12:
                    k = (radius - d) / d * (1.0 + 1e-9)
                    x += dx * k
                    y += dy * k
                    moved = True
        for k in range(spec.shape[0] + others):
            depth, nx, ny = body_depth(x, y, radius, obs, spec, pose, k, me)
            if depth > 0.0:
                touched = True
                x += nx * depth * (1.0 + 1e-9)
                y += ny * depth * (1.0 + 1e-9)
                moved = True
        if not moved:
            break
    bad = False
    if not touched:
        return x, y, touched, bad
    for s in range(segs.shape[0]):
        cx, cy = closest_on_segment(x, y, segs[s])
        if math.hypot(x - cx, y - cy) < radius - 1e-10:
            bad = True
    for k in range(spec.shape[0] + others):
        if body_depth(x, y, radius, obs, spec, pose, k, me)[0] > 1e-10:
            bad = True
    return x, y, touched, bad


@nb.njit(cache=True, nogil=True)
def body_depth(
    x: float,
    y: float,
    radius: float,
    obs: np.ndarray,
    spec: np.ndarray,
    pose: np.ndarray,
    k: int,
    me: int,
) -> tuple[float, float, float]:
    """Penetration of a robot at (x, y) into obstacle k < K, or robot k - K (none into itself)."""
    n = spec.shape[0]
    if k < n:
        if abs(x - obs[k, 0]) >= radius + spec[k, 1] or abs(y - obs[k, 1]) >= radius + spec[k, 2]:
            return -1.0, 0.0, 0.0
        return shape_depth(
            0, x, y, radius, radius, int(spec[k, 0]), obs[k, 0], obs[k, 1], spec[k, 1], spec[k, 2]
        )
    if (
        k - n == me
        or abs(x - pose[k - n, 0]) >= 2 * radius
        or abs(y - pose[k - n, 1]) >= 2 * radius
    ):
        return -1.0, 0.0, 0.0
    return shape_depth(0, x, y, radius, radius, 0, pose[k - n, 0], pose[k - n, 1], radius, radius)


@nb.njit(cache=True, nogil=True)
def read_one(
    x: float,
    y: float,
    th: float,
    segs: np.ndarray,
    ray_angles: np.ndarray,
    table: np.ndarray,
    radius: float,
    max_range: float,
    noise: np.ndarray,
    use_noise: bool,
    out: np.ndarray,
    obs: np.ndarray,
    spec: np.ndarray,
    pose: np.ndarray,
    me: int,
    robots: bool,
    faults: np.ndarray,
    idx: np.ndarray,
    near: np.ndarray,
) -> None:
    """Normalised readings of one robot's sensors into out (n_sensors,): walls, obstacles at obs
    (K, 4), other robots at pose (B, 3) with `robots`; then each sensor's fault (n_sensors, 2).
    idx (S,) and near (K + B, 4) are scratch space."""
    n_s, n_r = ray_angles.shape
    n_t = table.shape[0]
    reach = radius + max_range
    n_near = segments_within(x, y, segs, reach, idx)
    n_obs = spec.shape[0]
    n_any = n_obs + (pose.shape[0] if robots else 0)
    m = 0
    for k in range(n_any):
        if k < n_obs:
            ox, oy, ext = obs[k, 0], obs[k, 1], math.sqrt(spec[k, 1] ** 2 + spec[k, 2] ** 2)
        else:
            ox, oy, ext = pose[k - n_obs, 0], pose[k - n_obs, 1], radius
        d = math.sqrt((ox - x) ** 2 + (oy - y) ** 2)
        if k - n_obs != me and d < reach + ext:
            # its index, and the cone of directions (unit vector, cosine of the half angle) that
            # can meet the circle of radius ext around it
            near[m, 0] = k
            near[m, 1], near[m, 2] = (ox - x) / max(d, 1e-300), (oy - y) / max(d, 1e-300)
            near[m, 3] = math.sqrt(1.0 - (ext / d) ** 2) if d > ext else -2.0
            m += 1
    for i in range(n_s):
        acc = 0.0
        sd = 0.0
        for j in range(n_r):
            a = th + ray_angles[i, j]
            ca, sa = math.cos(a), math.sin(a)
            t = ray_distance(x, y, ca, sa, segs, idx, n_near, reach)
            if m > 0:
                t = min(t, ray_bodies(x, y, ca, sa, obs, spec, pose, radius, near, m))
            t -= radius
            t = max(0.0, min(t, max_range))
            k = 0
            while k < n_t - 2 and table[k + 1, 0] < t:
                k += 1
            d0, d1 = table[k, 0], table[k + 1, 0]
            w = min(1.0, max(0.0, (t - d0) / (d1 - d0)))
            v = table[k, 1] + w * (table[k + 1, 1] - table[k, 1])
            acc += v
            sd += v * (table[k, 2] + w * (table[k + 1, 2] - table[k, 2]))
        v = acc / n_r
        if use_noise:
            v += sd / n_r * noise[i]
        out[i] = min(1.0, max(0.0, v))
    for i in range(faults.shape[0]):
        fault = faults[i, 0]
        if fault == 1.0:
            out[i] = 0.0
        elif fault == 2.0:
            out[i] = faults[i, 1]
        elif fault == 3.0:
            out[i] = min(1.0, max(0.0, out[i] + faults[i, 1]))


@nb.njit(cache=True, nogil=True)
def ray_bodies(
    x: float,
    y: float,
    dx: float,
    dy: float,
    obs: np.ndarray,
    spec: np.ndarray,
    pose: np.ndarray,
    radius: float,
    near: np.ndarray,
    m: int,
) -> float:
    """Distance along the unit ray to the nearest of the obstacles and robots near[:m] (rows
    [k, cone]: k < K obstacle k at obs (K, 4), else robot k - K at pose (B, 3)), each tried only
    if the ray is in its cone; inf on a miss."""
    n_obs = spec.shape[0]
    t = np.inf
    for q in range(m):
        if dx * near[q, 1] + dy * near[q, 2] < near[q, 3] - 1e-9:
            continue
        k = int(near[q, 0])
        if k < n_obs:
            kind, ox, oy, hx, hy = int(spec[k, 0]), obs[k, 0], obs[k, 1], spec[k, 1], spec[k, 2]
        else:
            kind, ox, oy, hx, hy = 0, pose[k - n_obs, 0], pose[k - n_obs, 1], radius, radius
        t = min(t, ray_shape(x, y, dx, dy, kind, ox, oy, hx, hy))
    return t


@nb.njit(cache=True, nogil=True)
def step_kernel(
    pose,
    room,
    prev_room,
    collisions,
    in_contact,
    commands,
    segs,
    verts,
    offsets,
    room_ids,
    ray_angles,
    table,
    radius,
    axle,
    cm_per_step,
    max_speed,
    dt,
    max_range,
    noise,
    use_noise,
    readings,
    obs,
    waypoint,
    spec,
    waypoints,
    robots,
    faults,
):
    """Advance every robot (its obstacles first) one control step in place, then read the
    sensors of all."""
    for b in range(pose.shape[0]):
        if spec.shape[0] > 0:
            advance_obstacles(obs[b], waypoint[b], spec, waypoints, segs, dt)
        x, y, th = pose[b, 0], pose[b, 1], pose[b, 2]
        vl = min(max_speed, max(-max_speed, commands[b, 0])) * cm_per_step
        vr = min(max_speed, max(-max_speed, commands[b, 1])) * cm_per_step
        v = 0.5 * (vl + vr)
        w = (vr - vl) / axle
        if abs(w) * dt > 1e-9:
            nth = th + w * dt
            nx = x + v / w * (math.sin(nth) - math.sin(th))
            ny = y - v / w * (math.cos(nth) - math.cos(th))
        else:
            nth = th + w * dt
            nx = x + v * dt * math.cos(th + 0.5 * w * dt)
            ny = y + v * dt * math.sin(th + 0.5 * w * dt)
        nx, ny, touched, bad = resolve_contacts(nx, ny, segs, radius, obs[b], spec, pose, b, robots)
        if bad:
            nx, ny = x, y
            touched = True
        nth = math.atan2(math.sin(nth), math.cos(nth))
        pose[b, 0], pose[b, 1], pose[b, 2] = nx, ny, nth
        if touched and not in_contact[b]:
            collisions[b] += 1
        in_contact[b] = touched
        r = locate_point(nx, ny, verts, offsets)
        if r >= 0:
            rid = room_ids[r]
            if rid != room[b]:
                if room[b] > 0:
                    prev_room[b] = room[b]
                room[b] = rid
    read_kernel(
        pose,
        segs,
        ray_angles,
        table,
        radius,
        max_range,
        noise,
        use_noise,
        readings,
        obs,
        spec,
        robots,
        faults,
    )


@nb.njit(cache=True, nogil=True)
def read_kernel(
    pose,
    segs,
    ray_angles,
    table,
    radius,
    max_range,
    noise,
    use_noise,
    readings,
    obs,
    spec,
    robots,
    faults,
):
    """Sensor readings of every robot without moving, (B, n_sensors) in place."""
    idx = np.empty(segs.shape[0], dtype=np.int64)
    near = np.empty((spec.shape[0] + pose.shape[0], 4))
    for b in range(pose.shape[0]):
        read_one(
            pose[b, 0],
            pose[b, 1],
            pose[b, 2],
            segs,
            ray_angles,
            table,
            radius,
            max_range,
            noise[b],
            use_noise,
            readings[b],
            obs[b],
            spec,
            pose,
            b,
            robots,
            faults,
            idx,
            near,
        )


@nb.njit(cache=True, nogil=True)
def step_plain(
    pose,
    room,
    prev_room,
    collisions,
    in_contact,
    commands,
    segs,
    verts,
    offsets,
    room_ids,
    ray_angles,
    table,
    radius,
    axle,
    cm_per_step,
    max_speed,
    dt,
    max_range,
    noise,
    use_noise,
    readings,
):
    """`step_kernel` with no obstacles, no faults and the robots alone (fewer arguments to
    pass)."""
    step_kernel(
        pose,
        room,
        prev_room,
        collisions,
        in_contact,
        commands,
        segs,
        verts,
        offsets,
        room_ids,
        ray_angles,
        table,
        radius,
        axle,
        cm_per_step,
        max_speed,
        dt,
        max_range,
        noise,
        use_noise,
        readings,
        np.empty((pose.shape[0], 0, 4)),
        np.empty((pose.shape[0], 0), dtype=np.int64),
        _NO_SPEC,
        _NO_WAYPOINTS,
        False,
        _NO_FAULTS,
    )


__all__ = [
    "body_depth",
    "ray_bodies",
    "read_kernel",
    "read_one",
    "resolve_contacts",
    "step_kernel",
    "step_plain",
]
