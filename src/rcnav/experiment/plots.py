"""Matplotlib figures: worlds, robots, trajectories, localization traces. Kept out of the core."""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import TYPE_CHECKING

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.collections import LineCollection  # noqa: E402

from rcnav.env.robot import RobotParams, SensorParams  # noqa: E402
from rcnav.env.world import World  # noqa: E402
from rcnav.errors import ConfigError  # noqa: E402
from rcnav.fileio import atomic_write_bytes  # noqa: E402

if TYPE_CHECKING:
    from rcnav.experiment.closed_loop import ClosedLoopResult
    from rcnav.teacher.recording import Dataset


def save_figure(fig: plt.Figure, path: str | Path) -> Path:
    """Write a figure atomically in the format its suffix names (none: `.png` added); close it."""
    import io

    path = Path(path)
    if path.is_dir():
        plt.close(fig)
        raise ConfigError(f"{path}: is a directory; give the name of the figure file to write")
    if not path.suffix:
        path = path.with_name(path.name + ".png")
    fmt = path.suffix[1:].lower()
    kinds = fig.canvas.get_supported_filetypes()
    if fmt not in kinds:
        plt.close(fig)
        raise ConfigError(
            f"{path}: figures are written as {', '.join(sorted(kinds))}, not {path.suffix!r}"
        )
    buf = io.BytesIO()
    fig.savefig(buf, format=fmt, dpi=120, bbox_inches="tight")
    plt.close(fig)
    atomic_write_bytes(path, buf.getvalue())
    return path


def draw_world(ax: plt.Axes, world: World, labels: bool = True) -> None:
    """Walls, room boundaries (dashed), room numbers (goal rooms bold) and door centres."""
    for room in world.rooms:
        poly = np.vstack([room.polygon, room.polygon[:1]])
        ax.plot(poly[:, 0], poly[:, 1], ls="--", lw=0.6, color="0.7", zorder=1)
        if labels:
            cx, cy = _label_point(room.polygon)
            ax.text(
                cx,
                cy,
                str(room.id),
                ha="center",
                va="center",
                fontsize=14,
                fontweight="bold" if room.goal else "normal",
                color="tab:red" if room.goal else "0.35",
                zorder=3,
            )
    segs = world.segments
    ax.add_collection(LineCollection(segs.reshape(-1, 2, 2), colors="k", linewidths=2.0, zorder=2))
    if labels:
        for d in world.doors:
            ax.plot(*d.center, marker="o", ms=3, color="tab:orange", zorder=3)
    ax.set_xlim(-2, world.size[0] + 2)
    ax.set_ylim(-2, world.size[1] + 2)
    ax.set_aspect("equal")
    ax.set_xlabel("x (cm)")
    ax.set_ylabel("y (cm)")


def _label_point(poly: np.ndarray) -> tuple[float, float]:
    """The grid point inside the polygon farthest from its edges (where a label reads best)."""
    from rcnav.env.geometry import locate_points, min_distance_to_segments

    verts = np.ascontiguousarray(poly, dtype=np.float64)
    offs = np.array([0, len(poly)], dtype=np.int64)
    lo, hi = poly.min(0), poly.max(0)
    xs, ys = np.meshgrid(np.linspace(lo[0], hi[0], 31)[1:-1], np.linspace(lo[1], hi[1], 31)[1:-1])
    pts = np.column_stack([xs.ravel(), ys.ravel()])
    inside = pts[locate_points(pts, verts, offs) == 0]
    edges = np.ascontiguousarray(np.hstack([verts, np.roll(verts, -1, axis=0)]))
    k = int(np.argmax(min_distance_to_segments(inside, edges)))
    return float(inside[k, 0]), float(inside[k, 1])


def draw_robot(
    ax: plt.Axes,
    world: World,
    pose: np.ndarray,
    robot: RobotParams | None = None,
    sensors: SensorParams | None = None,
) -> None:
    """The robot body at pose (3,) with its sensor rays out to the first wall (or full range)."""
    from rcnav.env.simulator import SimParams, read_sensors

    robot = robot or RobotParams()
    sensors = sensors or SensorParams()
    params = SimParams(world, robot, dataclasses.replace(sensors, noise=False))
    x, y, th = pose
    ax.add_patch(plt.Circle((x, y), robot.radius, fc="tab:blue", ec="k", alpha=0.6, zorder=4))
    ax.plot([x, x + robot.radius * np.cos(th)], [y, y + robot.radius * np.sin(th)], "k-", zorder=5)
    vals = read_sensors(params, np.asarray(pose)[None, :])[0]
    t = sensors.table_array()
    for a, v in zip(np.deg2rad(sensors.angles_deg), vals, strict=True):
        d = np.interp(v, t[::-1, 1], t[::-1, 0]) if v > 0 else sensors.max_range
        e0 = np.array([x, y]) + robot.radius * np.array([np.cos(th + a), np.sin(th + a)])
        e1 = e0 + d * np.array([np.cos(th + a), np.sin(th + a)])
        ax.plot([e0[0], e1[0]], [e0[1], e1[1]], color="tab:red", lw=0.8, zorder=4)
        ax.text(e1[0], e1[1], f"{v:.2f}", fontsize=6, color="tab:red", zorder=5)


def world_figure(world: World, pose: np.ndarray | None = None) -> plt.Figure:
    """A figure of the world with a robot and its 8 sensor rays (at a default pose if none)."""
    fig, ax = plt.subplots(figsize=(6, 6 * world.size[1] / world.size[0] + 0.3))
    draw_world(ax, world)
    if pose is None:
        from rcnav.env.simulator import SimParams, sample_poses

        pose = sample_poses(SimParams(world), world.goal_rooms[:1], np.random.default_rng(0))[0]
    draw_robot(ax, world, pose)
    ax.set_title(f"world {world.name}: {world.n_rooms} rooms, goal rooms in red")
    return fig


def trajectories_figure(
    world: World, paths: list[np.ndarray], title: str = "", markers: bool = True
) -> plt.Figure:
    """Trajectories (each (T, 2+)) coloured green -> blue by progress, start circle, end cross."""
    fig, ax = plt.subplots(figsize=(6, 6 * world.size[1] / world.size[0] + 0.3))
    draw_world(ax, world)
    cmap = matplotlib.colors.LinearSegmentedColormap.from_list("gb", ["#00b000", "#0000ff"])
    for p in paths:
        p = np.asarray(p)[:, :2]
        if len(p) < 2:
            continue
        seg = np.stack([p[:-1], p[1:]], axis=1)
        lc = LineCollection(seg, cmap=cmap, linewidths=1.2, zorder=3)
        lc.set_array(np.linspace(0, 1, len(seg)))
        ax.add_collection(lc)
        if markers:
            ax.plot(*p[0], "o", mfc="none", mec="k", ms=8, zorder=6)
            ax.plot(*p[-1], "x", color="k", ms=8, mew=2, zorder=6)
    ax.set_title(title)
    return fig


def dataset_figure(
    world: World, data: Dataset, n_sequences: int = 2, n_steps: int = 6000
) -> plt.Figure:
    """A sample of recorded trajectories (like the paper's Fig. 4), coloured by time."""
    paths = [data.pose[b, :n_steps] for b in range(min(n_sequences, data.n_sequences))]
    seconds = min(n_steps, data.n_steps) * data.meta.get("robot", {}).get("dt", 0.032)
    return trajectories_figure(
        world,
        paths,
        title=f"{len(paths)} recorded drives in {world.name}, {seconds:.0f} s each "
        "(green -> blue: time)",
    )


def localization_figure(world: World, trace: dict, max_steps: int = 1500) -> plt.Figure:
    """Like the paper's Fig. 5: predicted (dots) vs true room (line) over test time, mistakes x."""
    fig, axes = plt.subplots(2, 1, figsize=(9, 5), sharex=True)
    for ax, (tkey, pkey, label) in zip(
        axes,
        (("true", "pred", "current room"), ("true_prev", "pred_prev", "previous room")),
        strict=True,
    ):
        true = np.asarray(trace[tkey])[:max_steps]
        pred = np.asarray(trace[pkey])[:max_steps]
        t = np.arange(len(true))
        ok = (true == pred) | (true == 0)
        ax.plot(t, true, color="0.6", lw=2.5, label="true", drawstyle="steps-post")
        ax.plot(t[ok], pred[ok], "k.", ms=2.5, label="predicted")
        ax.plot(t[~ok], pred[~ok], "kx", ms=5, label="mistake")
        ax.set_ylabel(label)
        ax.set_yticks(world.room_ids)
        acc = ok[true > 0].mean() if (true > 0).any() else float("nan")
        ax.set_title(f"{label}: {100 * acc:.1f} % correct in this window", fontsize=9)
    axes[0].legend(loc="upper right", fontsize=7, ncol=3)
    axes[-1].set_xlabel("localization time step (10 control steps = 0.32 s)")
    fig.suptitle(f"Localization on held-out test data, world {world.name}")
    fig.tight_layout()
    return fig


def runs_figure(
    world: World, result: ClosedLoopResult, title: str = "", max_runs: int = 4
) -> plt.Figure:
    """Like Fig. 6/7: a few closed-loop runs (one per start/goal pair where possible)."""
    seen, picked = set(), []
    for r in result.runs:
        key = (r.start_room, r.goal)
        if key not in seen and r.completed:
            seen.add(key)
            picked.append(r)
        if len(picked) >= max_runs:
            break
    paths = [result.poses[r.robot, r.start_step : r.start_step + r.steps] for r in picked]
    labels = ", ".join(f"{r.start_room}->{r.goal}" for r in picked)
    return trajectories_figure(world, paths, title=f"{title} ({labels})")


def kidnap_figure(world: World, result: ClosedLoopResult) -> plt.Figure:
    """Like Fig. 6c: a kidnapping run; the jump is drawn dashed."""
    run = next((r for r in result.runs if r.completed), result.runs[0])
    p = result.poses[run.robot, max(0, run.start_step - 300) : run.start_step + run.steps]
    jumps = np.flatnonzero(np.hypot(*np.diff(p[:, :2], axis=0).T) > 2.0)
    parts = np.split(p, jumps + 1)
    fig = trajectories_figure(
        world,
        parts,
        title=(
            f"kidnapping: new goal {run.goal}, moved to room {run.kidnapped_to}, "
            f"{'recovered' if run.completed else 'not recovered'}"
        ),
    )
    ax = fig.axes[0]
    for j in jumps:
        ax.plot(p[j : j + 2, 0], p[j : j + 2, 1], "r--", lw=1)
    return fig
