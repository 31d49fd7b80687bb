"""Plain re-implementations the tests check rcnav against (independent of rcnav's own code)."""

from __future__ import annotations

from collections import deque

import numpy as np


def door_graph(world) -> dict[int, set[int]]:
    """Neighbours of each room id, built from world.doors only."""
    g: dict[int, set[int]] = {r.id: set() for r in world.rooms}
    for d in world.doors:
        a, b = d.rooms
        g[a].add(b)
        g[b].add(a)
    return g


def bfs_hops(graph: dict[int, set[int]], start: int) -> dict[int, int]:
    """Door counts from `start` to every reachable room (breadth-first search)."""
    dist = {start: 0}
    q = deque([start])
    while q:
        u = q.popleft()
        for v in sorted(graph[u]):
            if v not in dist:
                dist[v] = dist[u] + 1
                q.append(v)
    return dist


def seg_dist(p: np.ndarray, segs: np.ndarray) -> np.ndarray:
    """Distances from points (N, 2) to segments (S, 4) -> (N, S), plain numpy."""
    p = np.atleast_2d(p)[:, None, :]
    a, b = segs[None, :, :2], segs[None, :, 2:]
    ab = b - a
    t = np.clip(((p - a) * ab).sum(-1) / (ab**2).sum(-1), 0.0, 1.0)
    return np.linalg.norm(a + t[..., None] * ab - p, axis=-1)


def wall_segments(world) -> np.ndarray:
    """Outer box plus the parsed walls, built here (not World.segments)."""
    w, h = world.size
    segs = [[0, 0, w, 0], [w, 0, w, h], [w, h, 0, h], [0, h, 0, 0]]
    for pts in world.walls:
        for p, q in zip(pts[:-1], pts[1:], strict=True):
            segs.append([*p, *q])
    return np.array(segs, dtype=float)


def write_signed_sidecar(side, meta: dict) -> None:
    """Write an edited sidecar with its 'meta_sha256' made to match (a crafted file, as opposed to
    a hand edit): SHA-256 of the body, every field but the header ones, as sorted compact JSON."""
    import hashlib
    import json

    header = ("kind", "format_version", "npz_sha256", "meta_sha256")
    body = {k: v for k, v in meta.items() if k not in header}
    text = json.dumps(body, sort_keys=True, separators=(",", ":"))
    side.write_text(json.dumps({**meta, "meta_sha256": hashlib.sha256(text.encode()).hexdigest()}))
