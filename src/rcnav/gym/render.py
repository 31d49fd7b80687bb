"""A small matplotlib renderer of a world and its robots (render modes "rgb_array", "human")."""

from __future__ import annotations

import numpy as np

from rcnav.env.robot import RobotParams
from rcnav.env.world import World


class Renderer:
    """Draws the walls, rooms (the goal room shaded) and robots; frames as (H, W, 3) uint8."""

    def __init__(self, world: World, robot: RobotParams | None = None, human: bool = False):
        from matplotlib.collections import LineCollection
        from matplotlib.patches import Circle, Polygon

        self.world, self.robot, self.human = world, robot or RobotParams(), human
        if human:
            import matplotlib.pyplot as plt

            self.fig = plt.figure(figsize=(6, 6 * world.size[1] / world.size[0]))
        else:
            from matplotlib.backends.backend_agg import FigureCanvasAgg
            from matplotlib.figure import Figure

            self.fig = Figure(figsize=(4, 4 * world.size[1] / world.size[0]), dpi=100)
            FigureCanvasAgg(self.fig)
        ax = self.ax = self.fig.add_axes((0.02, 0.02, 0.96, 0.96))
        self.rooms = {}
        for room in world.rooms:
            patch = Polygon(room.polygon, closed=True, fc="none", ec="0.75", ls="--", lw=0.6)
            ax.add_patch(patch)
            self.rooms[room.id] = patch
            cx, cy = room.polygon.mean(0)
            ax.text(cx, cy, str(room.id), ha="center", va="center", color="0.5", fontsize=9)
        segs = world.segments.reshape(-1, 2, 2)
        ax.add_collection(LineCollection(segs, colors="k", linewidths=2.0, zorder=2))
        ax.set_xlim(-2, world.size[0] + 2)
        ax.set_ylim(-2, world.size[1] + 2)
        ax.set_aspect("equal")
        ax.set_axis_off()
        self.body = Circle((0, 0), self.robot.radius, fc="tab:blue", ec="k", alpha=0.7, zorder=4)
        ax.add_patch(self.body)
        (self.heading,) = ax.plot([], [], "k-", zorder=5)
        (self.trail,) = ax.plot([], [], "-", color="tab:blue", lw=0.8, alpha=0.5, zorder=3)
        self._shaded = None

    def frame(self, pose: np.ndarray, goal: int, trail: np.ndarray | None = None) -> np.ndarray:
        """The picture of one robot at pose (3,) heading for room `goal`, (H, W, 3) uint8."""
        x, y, th = (float(v) for v in pose)
        if self._shaded != goal:
            for rid, patch in self.rooms.items():
                patch.set_facecolor((1.0, 0.85, 0.6, 0.5) if rid == goal else "none")
            self._shaded = goal
        self.body.center = (x, y)
        r = self.robot.radius
        self.heading.set_data([x, x + r * np.cos(th)], [y, y + r * np.sin(th)])
        if trail is not None and len(trail):
            self.trail.set_data(trail[:, 0], trail[:, 1])
        else:
            self.trail.set_data([], [])
        self.fig.canvas.draw()
        if self.human:
            self.fig.canvas.flush_events()
        return np.asarray(self.fig.canvas.buffer_rgba())[..., :3].copy()

    def show(self, pose: np.ndarray, goal: int, trail: np.ndarray | None = None) -> None:
        """Draw into the window (human mode)."""
        import matplotlib.pyplot as plt

        self.frame(pose, goal, trail)
        plt.pause(0.001)

    def close(self) -> None:
        """Close the figure."""
        if self.human:
            import matplotlib.pyplot as plt

            plt.close(self.fig)
