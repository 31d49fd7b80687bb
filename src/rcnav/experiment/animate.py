"""Animations of drives: the world with the robot, its IR rays and its trail, beside the true and
predicted current and previous room over time. GIF through Pillow; MP4 through the ffmpeg that
the `video` extra (imageio-ffmpeg) installs. Kept out of the numerical core, as `plots`."""

from __future__ import annotations

import tempfile
from pathlib import Path

import numpy as np
from matplotlib.animation import FFMpegWriter, FuncAnimation, PillowWriter
from matplotlib.artist import Artist
from matplotlib.collections import LineCollection
from matplotlib.lines import Line2D

from rcnav.env.robot import RobotParams
from rcnav.env.world import World
from rcnav.errors import ConfigError
from rcnav.experiment import plots
from rcnav.experiment.closed_loop import DriveRecord
from rcnav.fileio import atomic_write_bytes, writable_dir

plt = plots.plt  # (pyplot with the file backend `plots` chose)

#: the suffixes an animation may be written as
ANIMATION_SUFFIXES = (".gif", ".mp4")
#: at most this many frames: a drive of thousands of steps shows every k-th
MAX_FRAMES = 150
FPS = 12
VIDEO_HINT = 'pip install "rcnav[video]"'
#: the room panels' lines, by name
PANEL_LINES = ("true current", "predicted current", "true previous", "predicted previous")


def check_animation_path(path: str | Path) -> Path:
    """`path` if an animation can be written there (.gif; .mp4 with the video extra), else
    ConfigError (before any work)."""
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix not in ANIMATION_SUFFIXES:
        raise ConfigError(
            f"{path}: animations are written as {' or '.join(ANIMATION_SUFFIXES)}, "
            f"not {path.suffix or 'a name without a suffix'!r}"
        )
    if path.is_dir():
        raise ConfigError(f"{path}: is a directory; give the name of the file to write")
    if suffix == ".mp4":
        ffmpeg_path()
    return path


def start_animation_dir(out: str | Path) -> Path:
    """Create the folder animations go to and check that files can be written there (before
    the drives); ConfigError if it is a file."""
    return writable_dir(out)


def ffmpeg_path() -> str:
    """The ffmpeg binary of imageio-ffmpeg; ConfigError with the install hint without it."""
    try:
        import imageio_ffmpeg
    except ImportError:
        raise ConfigError(f"writing .mp4 needs imageio-ffmpeg: {VIDEO_HINT}") from None
    return imageio_ffmpeg.get_ffmpeg_exe()


def frame_rows(n_steps: int, max_frames: int = MAX_FRAMES) -> np.ndarray:
    """The rows of a drive of n_steps rows that are frames: every k-th (k as small as keeps
    them at most `max_frames`) and the last."""
    if max_frames < 2:
        raise ConfigError(
            f"animation: at least 2 frames (the first and the last), not {max_frames}"
        )
    k = max(1, -(-n_steps // (max_frames - 1)))
    rows = np.arange(0, n_steps, k)
    return rows if rows[-1] == n_steps - 1 else np.append(rows, n_steps - 1)


class _Background(Artist):
    """Pixels drawn once (a region of an Agg canvas of the figure's size), copied back first."""

    zorder = -10

    def __init__(self, region: object):
        super().__init__()
        self.region = region

    def draw(self, renderer: object) -> None:
        renderer.restore_region(self.region)


class DriveAnimation:
    """The figure of a drive and what each frame changes; `draw(row)` shows the drive up to
    row `row` (a row of the `DriveRecord`).

    What no frame changes (walls, axes, ticks, legends) is drawn once into an image under the
    figure; each frame then draws only the robot, its rays, the trail and the room lines.
    """

    def __init__(
        self,
        world: World,
        rec: DriveRecord,
        title: str = "",
        max_frames: int | None = None,
        dpi: int = 80,
    ):
        if rec.n_steps < 1:
            raise ConfigError("animation: the drive has no steps")
        self.world, self.rec = world, rec
        self.rows = frame_rows(rec.n_steps, MAX_FRAMES if max_frames is None else max_frames)
        self.time = np.arange(rec.n_steps) * rec.dt
        self.radius = RobotParams().radius
        size = (11.0, 5.4)
        static = plt.figure(figsize=size, dpi=dpi, layout="constrained")
        grid = static.add_gridspec(2, 2, width_ratios=(1.15, 1))
        axes = [static.add_subplot(grid[:, 0]), static.add_subplot(grid[0, 1])]
        axes.append(static.add_subplot(grid[1, 1], sharex=axes[1]))
        self._static_world(axes[0])
        for ax, col, label in ((axes[1], 0, "current"), (axes[2], 1, "previous")):
            self._static_rooms(ax, col, label)
        axes[2].set_xlabel("time since the drive began (s)")
        if title:
            static.suptitle(title, fontsize=10)
        static.canvas.draw()
        background = _Background(static.canvas.copy_from_bbox(static.bbox))
        boxes = [ax.get_position() for ax in axes]
        limits = [(ax.get_xlim(), ax.get_ylim()) for ax in axes]
        plt.close(static)

        self.fig = plt.figure(figsize=size, dpi=dpi)
        self.fig.add_artist(background)
        self.axes = []
        for box, (xlim, ylim) in zip(boxes, limits, strict=True):
            ax = self.fig.add_axes(box)
            ax.set_xlim(xlim)
            ax.set_ylim(ylim)
            ax.set_axis_off()
            self.axes.append(ax)
        self._moving_world(self.axes[0])
        self.panels: dict[str, Line2D] = {}
        self.cursors = []
        self._wrong: dict[str, np.ndarray] = {}
        for ax, col, label in ((self.axes[1], 0, "current"), (self.axes[2], 1, "previous")):
            self._moving_rooms(ax, col, label)

    def _static_world(self, ax: plt.Axes) -> None:
        plots.draw_world(ax, self.world)
        handles = [
            Line2D([], [], marker="o", ls="", mfc="tab:blue", mec="k", ms=9, label="robot"),
            Line2D([], [], color="tab:red", lw=0.8, label="IR rays (8)"),
            Line2D([], [], color="tab:blue", lw=1.2, label="trail"),
            Line2D([], [], marker="X", ls="", color="crimson", ms=8, label="contact"),
            *plots.world_legend_handles(),
        ]
        ax.legend(
            handles=handles,
            loc="upper center",
            bbox_to_anchor=(0.5, -0.12),
            ncol=3,
            fontsize=8,
            frameon=False,
        )
        ax.set_title(" ", fontsize=9)  # room for the frame's line

    def _static_rooms(self, ax: plt.Axes, col: int, label: str) -> None:
        rec = self.rec
        ids = set(self.world.room_ids.tolist())
        ids = sorted(ids | set(rec.rooms[:, col].tolist()) | set(rec.predicted[:, col].tolist()))
        ax.set_yticks(ids, [str(i) if i else "none" for i in ids])
        ax.set_ylim(min(ids) - 0.5, max(ids) + 0.5)
        ax.set_xlim(0, max(self.time[-1], rec.dt))
        ax.set_ylabel(f"{label} room")
        ax.grid(axis="y", color="0.9")
        if col == 0:
            handles = [
                Line2D([], [], color="0.6", lw=3, label="true"),
                Line2D([], [], marker=".", ls="", color="k", label="predicted"),
                Line2D([], [], marker="x", ls="", color="crimson", label="wrong"),
                Line2D([], [], color="tab:blue", lw=0.8, label="now"),
            ]
            ax.legend(
                handles=handles,
                loc="lower left",
                bbox_to_anchor=(0.0, 1.02),
                ncol=4,
                fontsize=8,
                frameon=False,
                borderaxespad=0.0,
            )

    def _moving_world(self, ax: plt.Axes) -> None:
        rec = self.rec
        (self.trail,) = ax.plot([], [], color="tab:blue", lw=1.2, zorder=3)
        self.rays = LineCollection([], colors="tab:red", linewidths=0.8, zorder=4)
        ax.add_collection(self.rays)
        self.body = plt.Circle((0, 0), self.radius, fc="tab:blue", ec="k", alpha=0.7, zorder=5)
        ax.add_patch(self.body)
        (self.heading,) = ax.plot([], [], "k-", lw=1.5, zorder=6)
        self.hit_rows = np.flatnonzero(np.diff(rec.collisions, prepend=0) > 0)
        (self.hits,) = ax.plot([], [], "X", color="crimson", ms=8, zorder=7)
        self.clock = ax.text(
            0.5, 1.01, "", transform=ax.transAxes, ha="center", va="bottom", fontsize=9
        )

    def _moving_rooms(self, ax: plt.Axes, col: int, label: str) -> None:
        rec = self.rec
        true, pred = rec.rooms[:, col], rec.predicted[:, col]
        (self.panels[f"true {label}"],) = ax.plot([], [], color="0.6", lw=3, drawstyle="steps-post")
        (self.panels[f"predicted {label}"],) = ax.plot([], [], "k.", ms=2.5)
        (self.panels[f"wrong {label}"],) = ax.plot([], [], "x", color="crimson", ms=4)
        self.cursors.append(ax.axvline(0, color="tab:blue", lw=0.8))
        self._wrong[label] = (true != pred) & (true > 0)

    def draw(self, row: int) -> None:
        """Show the drive up to row `row`."""
        rec, t, n = self.rec, self.time, row + 1
        x, y, th = rec.poses[row]
        self.trail.set_data(rec.poses[:n, 0], rec.poses[:n, 1])
        self.body.center = (x, y)
        self.heading.set_data([x, x + self.radius * np.cos(th)], [y, y + self.radius * np.sin(th)])
        self.rays.set_segments(plots.sensor_rays(rec.poses[row], rec.sensors[row]))
        # a ray that sees nothing within range is drawn faint
        self.rays.set_alpha(np.where(rec.sensors[row] > 0, 1.0, 0.3))
        hits = self.hit_rows[self.hit_rows <= row]
        self.hits.set_data(rec.poses[hits, 0], rec.poses[hits, 1])
        for col, label in ((0, "current"), (1, "previous")):
            true, pred = rec.rooms[:n, col], rec.predicted[:n, col]
            wrong = self._wrong[label][:n]
            self.panels[f"true {label}"].set_data(t[:n], true)
            self.panels[f"predicted {label}"].set_data(t[:n], pred)
            self.panels[f"wrong {label}"].set_data(t[:n][wrong], pred[wrong])
        for c in self.cursors:
            c.set_xdata([t[row], t[row]])
        end = ""
        if row == rec.n_steps - 1:
            end = ", reached" if rec.reached else ", not reached"
        self.clock.set_text(
            f"t = {t[row]:.1f} s (step {row} of {rec.n_steps - 1}), room {rec.start} -> "
            f"goal room {rec.goal}{end}, contacts {int(rec.collisions[row])}"
        )

    def animation(self, fps: int = FPS) -> FuncAnimation:
        """The matplotlib animation of the frames."""
        return FuncAnimation(
            self.fig,
            self.draw,
            frames=self.rows.tolist(),
            init_func=lambda: None,
            interval=1000 / fps,
            cache_frame_data=False,
        )


def save_animation(
    world: World,
    rec: DriveRecord,
    path: str | Path,
    title: str = "",
    max_frames: int | None = None,
    fps: int = FPS,
    dpi: int = 80,
) -> Path:
    """Write a drive's animation atomically as `path` (.gif or .mp4); returns the path.

    At most `max_frames` frames (None: `MAX_FRAMES`).
    """
    path = check_animation_path(path)
    max_frames = MAX_FRAMES if max_frames is None else max_frames
    mp4 = path.suffix.lower() == ".mp4"
    rc = {"animation.ffmpeg_path": ffmpeg_path()} if mp4 else {}
    anim = DriveAnimation(world, rec, title, max_frames, dpi)
    try:
        with tempfile.TemporaryDirectory(prefix="rcnav-animation-") as tmp, plt.rc_context(rc):
            out = Path(tmp) / f"frames{path.suffix.lower()}"
            if mp4:
                writer = FFMpegWriter(fps=fps, codec="h264", extra_args=["-pix_fmt", "yuv420p"])
            else:
                writer = PillowWriter(fps=fps)
            # (the frames drawn once each: FuncAnimation.save would draw each twice)
            with writer.saving(anim.fig, out, dpi):
                for row in anim.rows:
                    anim.draw(int(row))
                    writer.grab_frame()
            atomic_write_bytes(path, out.read_bytes())
    finally:
        plt.close(anim.fig)
    return path
