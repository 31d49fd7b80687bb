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
from matplotlib.lines import Line2D  # noqa: E402

from rcnav.env.robot import RobotParams, SensorParams  # noqa: E402
from rcnav.env.world import World  # noqa: E402
from rcnav.errors import ConfigError  # noqa: E402
from rcnav.fileio import atomic_write_bytes  # noqa: E402

if TYPE_CHECKING:
    from rcnav.experiment.closed_loop import ClosedLoopResult
    from rcnav.teacher.recording import Dataset


def check_figure_path(path: str | Path) -> Path:
    """The file a figure named `path` is written to (none: `.png` added); ConfigError if it is a
    directory or its suffix names no format matplotlib writes."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    path = Path(path)
    if path.is_dir():
        raise ConfigError(f"{path}: is a directory; give the name of the figure file to write")
    if not path.suffix:
        path = path.with_name(path.name + ".png")
    kinds = FigureCanvasAgg.get_supported_filetypes()
    if path.suffix[1:].lower() not in kinds:
        raise ConfigError(
            f"{path}: figures are written as {', '.join(sorted(kinds))}, not {path.suffix!r}"
        )
    return path


def save_figure(fig: plt.Figure, path: str | Path) -> Path:
    """Write a figure atomically in the format its suffix names (none: `.png` added); close it."""
    import io

    try:
        path = check_figure_path(path)
    except ConfigError:
        plt.close(fig)
        raise
    fmt = path.suffix[1:].lower()
    buf = io.BytesIO()
    fig.savefig(buf, format=fmt, dpi=120, bbox_inches="tight")
    plt.close(fig)
    atomic_write_bytes(path, buf.getvalue())
    return path


def draw_world(
    ax: plt.Axes, world: World, labels: bool = True, obstacles: np.ndarray | None = None
) -> None:
    """Walls, room boundaries (dashed), room numbers (goal rooms bold), door centres, and the
    obstacles (`draw_obstacles`) at their start or at `obstacles` (K, >= 2) [x, y, ...]."""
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
    draw_obstacles(ax, world, obstacles)
    ax.set_xlim(-2, world.size[0] + 2)
    ax.set_ylim(-2, world.size[1] + 2)
    ax.set_aspect("equal")
    ax.set_xlabel("x (cm)")
    ax.set_ylabel("y (cm)")


def draw_obstacles(ax: plt.Axes, world: World, at: np.ndarray | None = None) -> None:
    """The world's obstacles at their start or at `at` (K, >= 2): static ones filled grey, moving
    ones outlined, with an arrow for a straight mover's velocity (from its edge, two seconds'
    travel) or the dotted loop of a waypoint mover's path."""
    from matplotlib.patches import Circle, Rectangle

    for k, o in enumerate(world.obstacles):
        x, y = o.center if at is None else at[k, :2]
        style = {"lw": 1.2, "zorder": 2.5}
        if o.moving:
            style |= {"fc": "none", "ec": "tab:purple"}
        else:
            style |= {"fc": "0.55", "ec": "0.3"}
        if o.shape == "disc":
            ax.add_patch(Circle((x, y), o.radius, **style))
        else:
            w, h = o.size
            ax.add_patch(Rectangle((x - w / 2, y - h / 2), w, h, **style))
        if o.waypoints:
            loop = o.path()[1:]
            ax.plot(loop[:, 0], loop[:, 1], ls=":", lw=0.8, color="tab:purple", zorder=2.5)
        elif o.moving:
            vx, vy = o.velocity if at is None or at.shape[1] < 4 else at[k, 2:4]
            edge = max(o.half) / max(float(np.hypot(vx, vy)), 1e-12)
            ax.annotate(
                "",
                xy=(x + (edge + 2.0) * vx, y + (edge + 2.0) * vy),
                xytext=(x + edge * vx, y + edge * vy),
                arrowprops={"arrowstyle": "->", "color": "tab:purple", "lw": 1.0},
                zorder=2.5,
            )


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
    for (e0, e1), v in zip(sensor_rays(pose, vals, robot, sensors), vals, strict=True):
        ax.plot([e0[0], e1[0]], [e0[1], e1[1]], color="tab:red", lw=0.8, zorder=4)
        ax.text(e1[0], e1[1], f"{v:.2f}", fontsize=6, color="tab:red", zorder=5)


def sensor_rays(
    pose: np.ndarray,
    readings: np.ndarray,
    robot: RobotParams | None = None,
    sensors: SensorParams | None = None,
) -> np.ndarray:
    """The IR rays (8, 2, 2) [from, to] of a robot at pose (3,), each as long as the distance
    its reading (8,) stands for (full range where it reads nothing)."""
    robot = robot or RobotParams()
    sensors = sensors or SensorParams()
    x, y, th = np.asarray(pose, dtype=np.float64)
    t = sensors.table_array()
    v = np.asarray(readings, dtype=np.float64)
    d = np.where(v > 0, np.interp(v, t[::-1, 1], t[::-1, 0]), sensors.max_range)
    a = th + np.deg2rad(sensors.angles_deg)
    u = np.column_stack([np.cos(a), np.sin(a)])
    e0 = np.array([x, y]) + robot.radius * u
    return np.stack([e0, e0 + d[:, None] * u], axis=1)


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


#: one colour per drive in a figure (qualitative; not the doors' orange nor the goal rooms' red)
PATH_COLOURS = tuple(
    matplotlib.colormaps["tab10"].colors[i] for i in (0, 2, 4, 5, 6, 9, 8, 7)
) + tuple(matplotlib.colormaps["Dark2"].colors)


def world_legend_handles() -> list[Line2D]:
    """Legend entries for what `draw_world` draws: door centres and goal rooms."""
    return [
        Line2D([], [], marker="o", ls="", ms=4, color="tab:orange", label="door (centre)"),
        Line2D([], [], marker="$1$", ls="", ms=7, color="tab:red", label="goal room (id)"),
    ]


#: start and end markers of a drive (filled with its colour where a face is drawn)
START = {"marker": "o", "ms": 9, "mfc": "white", "mew": 2.0}
END = {"marker": "X", "ms": 10, "mec": "k", "mew": 0.8}


def draw_path(
    ax: plt.Axes, path: np.ndarray, colour: object, t0: float = 0.0, t1: float = 1.0
) -> None:
    """A drive (T, 2+) in one colour, thin and faint at progress t0, thick and solid at t1."""
    p = np.asarray(path)[:, :2]
    if len(p) < 2:
        return
    f = np.linspace(t0, t1, len(p) - 1)
    rgba = np.tile(matplotlib.colors.to_rgba(colour), (len(f), 1))
    rgba[:, 3] = 0.35 + 0.65 * f
    seg = np.stack([p[:-1], p[1:]], axis=1)
    ax.add_collection(LineCollection(seg, colors=rgba, linewidths=0.8 + 1.6 * f, zorder=3))


def progress_handle() -> Line2D:
    """A legend entry for `draw_path`'s progress along a drive."""
    return Line2D([], [], color="0.4", lw=1.5, label="faint, thin -> solid, thick: time")


def _legend(ax: plt.Axes, handles: list[Line2D], title: str | None = None) -> None:
    ax.legend(
        handles=handles,
        loc="upper left",
        bbox_to_anchor=(1.02, 1.0),
        fontsize=8,
        title=title,
        title_fontsize=8,
        frameon=False,
        borderaxespad=0.0,
    )


def trajectories_figure(
    world: World,
    paths: list[np.ndarray],
    title: str = "",
    markers: bool = True,
    labels: list[str] | None = None,
) -> plt.Figure:
    """Drives (each (T, 2+)) in a colour each, faint -> solid with progress, start circle, end
    cross, and a legend naming the drives (`labels`, default "drive 1", ...)."""
    h = 6 * world.size[1] / world.size[0] + 0.3
    fig, ax = plt.subplots(figsize=(8.6, max(h, 4.0)))
    draw_world(ax, world)
    labels = labels or [f"drive {k + 1}" for k in range(len(paths))]
    handles = []
    for k, (p, label) in enumerate(zip(paths, labels, strict=True)):
        colour = PATH_COLOURS[k % len(PATH_COLOURS)]
        p = np.asarray(p)[:, :2]
        draw_path(ax, p, colour)
        if markers and len(p):
            ax.plot(*p[0], ls="", mec=colour, zorder=6, **START)
            ax.plot(*p[-1], ls="", mfc=colour, zorder=6, **END)
        handles.append(Line2D([], [], color=colour, lw=2.2, label=label))
    if markers:
        handles += [
            Line2D([], [], ls="", mec="k", label="start", **START),
            Line2D([], [], ls="", mfc="0.5", label="end", **END),
        ]
    handles += [progress_handle(), *world_legend_handles()]
    _legend(ax, handles)
    ax.set_title(title, fontsize=10)
    return fig


def dataset_figure(
    world: World, data: Dataset, n_sequences: int = 2, n_steps: int = 6000
) -> plt.Figure:
    """A sample of recorded trajectories (like the paper's Fig. 4), a colour each."""
    paths = [data.pose[b, :n_steps] for b in range(min(n_sequences, data.n_sequences))]
    seconds = min(n_steps, data.n_steps) * data.meta.get("robot", {}).get("dt", 0.032)
    return trajectories_figure(
        world,
        paths,
        title=f"{len(paths)} recorded supervisor drives in {world.name}, {seconds:.0f} s each",
        labels=[f"sequence {b}" for b in range(len(paths))],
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
    """Like Fig. 6/7: a few completed closed-loop runs (one per start/goal pair where possible),
    a colour each."""
    seen, picked = set(), []
    for r in result.runs:
        key = (r.start_room, r.goal)
        if key not in seen and r.completed:
            seen.add(key)
            picked.append(r)
        if len(picked) >= max_runs:
            break
    paths = [result.poses[r.robot, r.start_step : r.start_step + r.steps] for r in picked]
    labels = [
        f"room {r.start_room} -> {r.goal}, {r.steps * result.dt:.0f} s"
        + ("" if r.shortest else " (detour)")
        for r in picked
    ]
    if not picked:
        title += " (no completed run to show)"
    return trajectories_figure(world, paths, title=title, labels=labels)


#: markers of the kidnapping figure, beyond START and END
TAKEN = {"marker": "^", "ms": 10, "mfc": "white", "mec": "crimson", "mew": 2.0}
PUT_DOWN = {"marker": "v", "ms": 10, "mfc": "crimson", "mec": "k"}


def _kidnap_picks(runs: list, n: int) -> list:
    """Up to n kidnapping runs to show: recovered ones and, if there is one, a failure."""
    done = [r for r in runs if r.completed]
    failed = [r for r in runs if not r.completed]
    picks = done[: n - 1] + failed[:1] if failed else done[:n]
    return picks + [r for r in runs if r not in picks][: n - len(picks)]


def _kidnap_title(run, dt: float) -> str:
    """'goal 1, moved to 2: recovered in 25 s (room right after 3 s)' and the like."""
    if run.relocalized >= 0:
        room = f"room right after {run.relocalized * dt:.0f} s"
    else:
        room = "room never right"
    if run.completed:
        return f"goal {run.goal}, moved to {run.kidnapped_to}: recovered in " + (
            f"{(run.steps - run.kidnap_step) * dt:.0f} s ({room})"
        )
    return f"goal {run.goal}, moved to {run.kidnapped_to}: not recovered ({room})"


def _draw_kidnap_run(ax: plt.Axes, world: World, result: ClosedLoopResult, run, before: int):
    """One kidnapping run on `ax`: its path from `before` steps before its new goal, the move
    by hand dashed. Returns (steps shown before the new goal, steps from it to the kidnap)."""
    first = max(0, run.start_step - before)
    p = result.poses[run.robot, first : run.start_step + run.steps, :2]
    jumps = np.flatnonzero(np.hypot(*np.diff(p, axis=0).T) > 2.0)
    draw_world(ax, world)
    colour = PATH_COLOURS[0]
    bounds = [0, *(jumps + 1), len(p)]
    for a, b in zip(bounds[:-1], bounds[1:], strict=True):
        draw_path(ax, p[a:b], colour, a / len(p), (b - 1) / len(p))
    for j in jumps:
        ax.plot(p[j : j + 2, 0], p[j : j + 2, 1], ls="--", color="crimson", lw=1, zorder=4)
        ax.plot(*p[j], ls="", zorder=7, **TAKEN)
        ax.plot(*p[j + 1], ls="", zorder=7, **PUT_DOWN)
    ax.plot(*p[0], ls="", mec=colour, zorder=6, **START)
    ax.plot(*p[-1], ls="", mfc=colour, zorder=6, **END)
    lead = run.start_step - first
    return lead, (int(jumps[0]) + 1 - lead if len(jumps) and jumps[0] >= lead else None)


def kidnap_figure(
    world: World, result: ClosedLoopResult, before: int = 300, max_runs: int = 4
) -> plt.Figure:
    """Like Fig. 6c, for up to `max_runs` kidnapping runs side by side: each from `before` steps
    before its new goal, the move by hand dashed, start, taken, put down and end marked, and
    whether and when it recovered in its title."""
    picks = _kidnap_picks(list(result.runs), max_runs)
    cols = min(2, len(picks))
    rows = -(-len(picks) // cols)
    w = 4.6 * cols + 2.2
    h = rows * (4.2 * world.size[1] / world.size[0] + 0.6)
    fig, axes = plt.subplots(rows, cols, figsize=(w, max(h, 3.6)), squeeze=False)
    for ax in axes.flat[len(picks) :]:
        ax.set_visible(False)
    lead = after = None
    for ax, run in zip(axes.flat, picks, strict=False):
        shown = _draw_kidnap_run(ax, world, result, run, before)
        if lead is None:
            lead, after = shown
        ax.set_title(_kidnap_title(run, result.dt), fontsize=9)
    taken = f", {after} steps after it" if after is not None else ""
    handles = [
        Line2D([], [], ls="", mec="k", label=f"start, {lead} steps before the new goal", **START),
        Line2D([], [], ls="", label=f"taken{taken}", **TAKEN),
        Line2D([], [], ls="", label="put down (its room in the title)", **PUT_DOWN),
        Line2D([], [], color="crimson", ls="--", lw=1, label="moved by hand"),
        Line2D([], [], ls="", mfc="0.5", label="end", **END),
        progress_handle(),
        *world_legend_handles(),
    ]
    fig.legend(handles=handles, loc="lower center", ncol=4, fontsize=8, frameon=False)
    fig.tight_layout(rect=(0, 0.12 if rows == 1 else 0.07, 1, 1))
    return fig


def kidnap_recovery_figure(results: dict[str, ClosedLoopResult]) -> plt.Figure:
    """Per kidnapping protocol, the share of kidnapped runs whose predicted current room is right
    again (left) and whose goal is reached (right) within t seconds of the kidnap."""
    fig, axes = plt.subplots(1, 2, figsize=(9.0, 3.6), sharey=True)
    for k, (protocol, res) in enumerate(results.items()):
        runs = [r for r in res.runs if r.kidnapped_to]
        if not runs:
            continue
        reloc = [r.relocalized for r in runs if r.relocalized >= 0]
        goal = [r.steps - r.kidnap_step for r in runs if r.completed]
        for ax, steps in zip(axes, (reloc, goal), strict=True):
            t = np.sort(np.asarray(steps, dtype=float)) * res.dt
            share = np.arange(1, len(t) + 1) / len(runs)
            ax.step(
                np.r_[0.0, t],
                np.r_[0.0, share],
                where="post",
                color=PATH_COLOURS[k],
                label=f"{protocol} ({len(steps)} / {len(runs)})",
            )
    for ax, what in zip(axes, ("predicted room right again", "goal reached"), strict=True):
        ax.set_xlabel("seconds after the kidnap")
        ax.set_title(what, fontsize=10)
        ax.set_ylim(0, 1.02)
        ax.grid(alpha=0.3)
        ax.legend(loc="lower right", fontsize=8)
    axes[0].set_ylabel("share of kidnapped runs")
    fig.tight_layout()
    return fig


def sweep_figure(summary: dict) -> plt.Figure:
    """A sweep's per-seed differences in completions against its baseline, one column a variant
    (points: seeds; bar: mean +- standard error)."""
    rows = [v for v in summary["variants"] if "paired" in v]
    fig, ax = plt.subplots(figsize=(max(4.0, 1.2 * len(rows) + 2.0), 3.8))
    rng = np.random.default_rng(0)  # jitter of the points only
    for i, v in enumerate(rows):
        d = np.asarray(v["paired"]["diffs"], dtype=float)
        ax.scatter(i + rng.uniform(-0.15, 0.15, d.size), d, s=14, color="0.55", zorder=2)
        se = v["paired"]["per_seed_se"]
        ax.errorbar(
            i, d.mean(), yerr=se or 0.0, fmt="o", color="crimson", capsize=5, ms=6, zorder=3
        )
    ax.axhline(0.0, color="k", lw=0.8)
    ax.set_xticks(range(len(rows)), [v["variant"] for v in rows], rotation=20, ha="right")
    ax.set_ylabel("completions a seed, minus the baseline's")
    ax.set_title(f"{summary['world']}: against {summary['baseline']} (grey: seeds)", fontsize=10)
    ax.grid(axis="y", alpha=0.3)
    fig.tight_layout()
    return fig
