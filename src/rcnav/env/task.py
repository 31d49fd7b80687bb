"""Rules of the navigation task shared by the evaluation and the Gymnasium environment."""

from __future__ import annotations

import numpy as np

from rcnav.env.robot import RobotParams
from rcnav.env.world import World


def time_limit(
    world: World, start_xy: np.ndarray, rooms: list[int], robot: RobotParams | None = None
) -> int:
    """Steps allowed for a route `rooms` from `start_xy` (2,): 3x the doorway polyline length
    (`World.path_length`) at 70 % of top speed, plus 20 s."""
    robot = robot or RobotParams()
    length = world.path_length(rooms, np.asarray(start_xy))
    per_step = 0.7 * robot.max_cm_s * robot.dt
    return int(3 * length / per_step + 20 / robot.dt)


class GoalDistance:
    """Door-graph geodesic distance (cm) to a goal room: `World.path_length` along
    `World.route(room, goal)` from a point, as tables for batches."""

    def __init__(self, world: World):
        self.world = world
        R = world.n_rooms
        centroids = np.array([r.polygon.mean(0) for r in world.rooms])
        # the first point to head for (next door's centre, or the goal centroid inside the goal
        # room) and the polyline length from there, per (current index, goal index)
        self.first = np.empty((R, R, 2))
        self.rest = np.zeros((R, R))
        for c, cid in enumerate(world.room_ids):
            for g, gid in enumerate(world.room_ids):
                route = world.route(int(cid), int(gid))
                if len(route) == 1:
                    self.first[c, g] = centroids[g]
                    continue
                door = np.asarray(world.door_between(route[0], route[1]).center, dtype=float)
                self.first[c, g] = door
                self.rest[c, g] = world.path_length(route[1:], door)

    def __call__(self, xy: np.ndarray, room: np.ndarray, goal: np.ndarray) -> np.ndarray:
        """Distances (B,) of points (B, 2) in room ids (B,) to goal room ids (B,)."""
        c = self.world.index_lut[room]
        g = self.world.index_lut[goal]
        d = xy - self.first[c, g]
        return np.sqrt(d[:, 0] ** 2 + d[:, 1] ** 2) + self.rest[c, g]


__all__ = ["GoalDistance", "time_limit"]
