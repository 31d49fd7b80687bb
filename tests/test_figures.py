"""Figures and reports a newcomer can read: legends, a colour a run, distinct markers, captions."""

from __future__ import annotations

import numpy as np
import pytest
from matplotlib.collections import LineCollection
from matplotlib.colors import to_rgb

from rcnav.cli import main, package_version
from rcnav.experiment import plots
from rcnav.experiment.closed_loop import ClosedLoopResult, Run
from rcnav.experiment.report import FIGURE_CAPTIONS, FIGURES, markdown_report


def _legend(fig) -> dict[str, object]:
    legend = fig.axes[0].get_legend()
    assert legend is not None
    return {t.get_text(): h for t, h in zip(legend.get_texts(), legend.legend_handles, strict=True)}


def _path_colours(fig) -> list[tuple[float, float, float]]:
    """The (opaque) colour of each drawn path, in drawing order."""
    out = []
    for c in fig.axes[0].collections:
        if isinstance(c, LineCollection) and len(c.get_colors()) > 1:  # not the walls
            rgba = c.get_colors()
            assert len({tuple(x[:3]) for x in rgba}) == 1  # one colour along a path ...
            assert rgba[0, 3] < rgba[-1, 3]  # ... faint at its start, solid at its end
            out.append(tuple(rgba[0, :3]))
    return out


def _line(x0, y0, x1, y1, n=50):
    return np.column_stack([np.linspace(x0, x1, n), np.linspace(y0, y1, n), np.zeros(n)])


def _result(paths: list[np.ndarray], runs: list[Run]) -> ClosedLoopResult:
    T = max(len(p) for p in paths)
    poses = np.stack([np.vstack([p, np.repeat(p[-1:], T - len(p), axis=0)]) for p in paths])
    return ClosedLoopResult(runs=runs, poses=poses)


def _run(robot, start, goal, steps, **kw) -> Run:
    return Run(robot, start, goal, [start, 4, goal], True, True, 0, steps, 10_000, **kw)


def test_trajectories_have_a_colour_each_and_a_legend(e1):
    paths = [_line(30, 60, 80, 40), _line(80, 60, 130, 40), _line(130, 60, 30, 40)]
    fig = plots.trajectories_figure(e1, paths, labels=["a", "b", "c"])
    legend = _legend(fig)
    assert {"a", "b", "c", "start", "end", "door (centre)", "goal room (id)"} <= set(legend)
    assert any("time" in k for k in legend)
    colours = _path_colours(fig)
    assert len(colours) == 3 and len(set(colours)) == 3
    for name, colour in zip("abc", colours, strict=True):
        assert to_rgb(legend[name].get_color()) == pytest.approx(colour)
    assert legend["start"].get_marker() != legend["end"].get_marker()
    plots.plt.close(fig)


def test_runs_figure_names_each_run_in_its_colour(e1):
    paths = [_line(30, 60, 130, 60), _line(130, 60, 80, 60)]
    runs = [_run(0, 1, 3, 50), _run(1, 3, 2, 50)]
    fig = plots.runs_figure(e1, _result(paths, runs), "runs")
    legend = _legend(fig)
    assert {"room 1 -> 3, 2 s", "room 3 -> 2, 2 s"} <= set(legend)
    assert len(set(_path_colours(fig))) == 2
    plots.plt.close(fig)


def test_kidnap_figure_marks_its_events_distinctly(e1):
    before, after = _line(130, 60, 135, 70, 40), _line(30, 120, 40, 60, 60)
    run = _run(0, 3, 2, 70, kidnapped_to=1, start_step=20, kidnap_step=20, relocalized=5)
    fig = plots.kidnap_figure(e1, _result([np.vstack([before, after])], [run]), before=20)
    legend = fig.legends[0]
    legend = {
        t.get_text(): h for t, h in zip(legend.get_texts(), legend.legend_handles, strict=True)
    }
    names = ["start, 20 steps before the new goal", "taken, 20 steps after it"]
    names += ["put down (its room in the title)", "end"]
    assert set(names) <= set(legend) and "moved by hand" in legend
    markers = [(legend[n].get_marker(), to_rgb(legend[n].get_markerfacecolor())) for n in names]
    assert len(set(markers)) == len(names)
    # the markers sit where the robot was taken and put down
    ax = fig.axes[0]
    spots = {tuple(np.round(ln.get_xydata()[0], 6)) for ln in ax.lines if len(ln.get_xydata())}
    assert tuple(np.round(before[-1, :2], 6)) in spots and tuple(after[0, :2]) in spots
    assert "recovered in 2 s (room right after 0 s)" in ax.get_title()
    plots.plt.close(fig)


def test_kidnap_figure_shows_several_runs_and_a_failure(e1):
    """Up to four runs, a panel each, a failed one among them when there is one; each title says
    where the robot was moved, whether it recovered and when its room was right again."""
    paths, runs = [], []
    for b in range(6):
        paths.append(np.vstack([_line(130, 60, 135, 70, 40), _line(30, 120, 40, 60, 60)]))
        done = b != 4
        runs.append(
            Run(
                b,
                3,
                2,
                [1, 4, 2],
                done,
                done,
                0,
                70,
                100,
                kidnapped_to=1,
                start_step=20,
                kidnap_step=20,
                relocalized=-1 if b == 4 else 10,
            )
        )
    fig = plots.kidnap_figure(e1, _result(paths, runs), before=20)
    titles = [ax.get_title() for ax in fig.axes if ax.get_visible()]
    assert len(titles) == 4 and all("moved to 1" in t for t in titles)
    assert sum("not recovered (room never right)" in t for t in titles) == 1
    assert sum("recovered in" in t for t in titles) == 3
    plots.plt.close(fig)


def test_dataset_figure_keeps_sequences_apart(e1):
    from rcnav.teacher.recording import record

    data = record(e1, 400, n_robots=2, seed=3)
    fig = plots.dataset_figure(e1, data, 2, 200)
    assert {"sequence 0", "sequence 1"} <= set(_legend(fig))
    assert len(set(_path_colours(fig))) == 2
    plots.plt.close(fig)


def test_report_md_embeds_the_figures_it_wrote():
    report = {
        "world": "e1",
        "seed": 0,
        "wall_time_s": 1.0,
        "navigation": {"runs": 1, "completed": 1, "shortest_path": 1, "collisions": 0},
        "figures": ["localization.png", "trajectories.png"],
    }
    md = markdown_report(report)
    for name in report["figures"]:
        alt, caption = FIGURE_CAPTIONS[name]
        assert f"![{alt}]({name})" in md
        assert f"*{caption}*" in md
    assert "(kidnapping.png)" not in md
    assert "## Figures" not in markdown_report({**report, "figures": []})
    assert set(FIGURE_CAPTIONS) == set(FIGURES)  # every figure a run may write has a caption


def test_version_is_the_packages(capsys):
    from importlib.metadata import PackageNotFoundError, version

    import rcnav

    try:
        want = version("rcnav")
    except PackageNotFoundError:
        want = rcnav.__version__
    assert package_version() == want
    with pytest.raises(SystemExit) as e:
        main(["--version"])
    assert e.value.code == 0
    assert capsys.readouterr().out == f"rcnav {want}\n"


def test_version_falls_back_on_the_source_tree(monkeypatch):
    import importlib.metadata

    import rcnav

    def missing(name):
        raise importlib.metadata.PackageNotFoundError(name)

    monkeypatch.setattr(importlib.metadata, "version", missing)
    assert package_version() == rcnav.__version__


def test_help_ends_with_examples(capsys):
    with pytest.raises(SystemExit):
        main(["--help"])
    out = capsys.readouterr().out
    examples = out[out.index("examples:") :]
    assert "rcnav reproduce --world e1" in examples and "--out drive.gif" in examples
    assert out.rstrip().endswith("rcnav COMMAND --help")
