"""The reproduction's report: our figures beside the paper's (Markdown) and its figures."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from rcnav.env.world import World
from rcnav.experiment.closed_loop import ClosedLoopResult
from rcnav.experiment.paper import paper_results
from rcnav.rchc.model import RCHC


def markdown_report(report: dict[str, Any]) -> str:
    """A table of our figures beside the paper's, and the figures the run wrote."""
    world = report["world"]
    paper = paper_results(world, report.get("world_sha256"))
    loc, nav = report.get("localization", {}), report["navigation"]

    def pct(x: float | None) -> str:
        return "-" if x is None else f"{100 * x:.2f} %"

    def frac(a: int | None, b: int | None) -> str:
        return "-" if a is None or b is None else f"{a} / {b}"

    rows = [
        (
            "Localization, current room (test set)",
            pct(loc.get("current_accuracy")),
            pct(paper.get("current_accuracy")),
        ),
        (
            "Localization, previous room (test set)",
            pct(loc.get("previous_accuracy")),
            pct(paper.get("previous_accuracy")),
        ),
        (
            "Navigation, shortest path",
            frac(nav["shortest_path"], nav["runs"]),
            frac(paper.get("shortest_path"), paper.get("runs")),
        ),
        (
            "Navigation, task completion",
            frac(nav["completed"], nav["runs"]),
            frac(paper.get("completed"), paper.get("runs")),
        ),
        (
            "Navigation, collisions (contact events)",
            str(nav["collisions"]),
            "-" if paper.get("collisions") is None else str(paper["collisions"]),
        ),
    ]
    if "navigation_any_start" in report:
        a = report["navigation_any_start"]
        rows.append(
            (
                "Navigation from any room (intermediate ones included), shortest / completed",
                f"{frac(a['shortest_path'], a['runs'])}, {frac(a['completed'], a['runs'])}",
                "expected (Sec. III)",
            )
        )
        if a.get("per_start"):
            cells = [
                f"{room}: {frac(v['completed'], v['runs'])}" for room, v in a["per_start"].items()
            ]
            rows.append(
                ("Navigation from any room, completed by start room", ", ".join(cells), "-")
            )
    for protocol, k in report.get("kidnapping", {}).items():
        paper_cell = "shown (Fig. 6c)" if protocol == "paper" else "-"
        name = f"Kidnapping ({protocol} protocol)"
        rows.append((f"{name}, recovered", frac(k["recovered"], k["runs"]), paper_cell))
        for key, what in (("steps_to_relocalize", "room right again"), ("steps_to_goal", "goal")):
            q = k.get(key)
            if q:
                cell = f"median {q['median']:.0f}, 90th percentile {q['p90']:.0f} (n = {q['n']})"
                rows.append((f"{name}, steps from the kidnap until the {what}", cell, "-"))
        if k.get("by_room_moved_to"):
            cells = [
                f"{room}: {frac(v['recovered'], v['runs'])}"
                for room, v in k["by_room_moved_to"].items()
            ]
            rows.append((f"{name}, recovered by the room moved to", ", ".join(cells), "-"))
    if "localization_perturbed" in report:
        lp = report["localization_perturbed"]
        rows.insert(
            2,
            (
                "Localization on a test drive with perturbation bursts, current / previous",
                f"{pct(lp['current_accuracy'])} / {pct(lp['previous_accuracy'])}",
                "-",
            ),
        )
    cl = nav.get("closed_loop_localization", {})
    rows.append(
        (
            "Closed-loop localization, current / previous",
            f"{pct(cl.get('current_accuracy'))} / {pct(cl.get('previous_accuracy'))}",
            "-",
        )
    )
    by_room = cl.get("current_by_room")
    if by_room:
        total = sum(v["updates"] for v in by_room.values())
        cells = [
            f"{room}: {pct(v['accuracy'])} ({v['updates'] / total:.0%} of the time)"
            for room, v in by_room.items()
        ]
        rows.append(("Closed-loop localization by true current room", ", ".join(cells), "-"))
    if "navigation_oracle_rooms" in report:
        o = report["navigation_oracle_rooms"]
        rows.append(
            (
                "Oracle rooms (ablation" + "): shortest / completed",
                f"{o['shortest_path']} / {o['completed']} of {o['runs']}",
                "-",
            )
        )
    lines = [
        f"# RC-HC reproduction in world `{world}`",
        "",
        f"seed {report['seed']}, wall time {report['wall_time_s']:.1f} s",
        "",
        "| measure | rcnav | paper |",
        "|---|---|---|",
        *[f"| {a} | {b} | {c} |" for a, b, c in rows],
        "",
        "Failure categories of the navigation runs: "
        + ", ".join(f"{k}: {v}" for k, v in sorted(nav.get("failure_categories", {}).items())),
        "",
    ]
    if nav.get("per_route"):
        lines += [
            "| route (start -> goal) | runs | completed | shortest path |",
            "|---|---|---|---|",
            *[
                f"| {k} | {v['runs']} | {v['completed']} | {v['shortest']} |"
                for k, v in nav["per_route"].items()
            ],
            "",
        ]
    if nav.get("wrong_doorways"):
        lines += [
            "Where runs first left a shortest path (doorway from -> into: runs): "
            + ", ".join(f"{k}: {v}" for k, v in nav["wrong_doorways"].items()),
            "",
        ]
    lines += _figure_lines(report.get("figures", []))
    if "seeds" in report:
        s = report["seeds"]
        lines += [
            "## Across reservoir seeds",
            "",
            "| measure | mean | std | per seed |",
            "|---|---|---|---|",
        ]
        for key, vals in s["values"].items():
            lines.append(
                f"| {key} | {np.mean(vals):.4g} | {np.std(vals):.3g} | "
                f"{', '.join(f'{v:.4g}' for v in vals)} |"
            )
        lines.append("")
    if report.get("ablations"):
        seeds = report.get("seeds", {}).get("seeds", [report["seed"]])
        base = report["ablations_baseline"]
        lines += [
            f"## Ablations (seeds {', '.join(map(str, seeds))}, each trained and evaluated "
            "from scratch; counts summed over seeds)",
            "",
            "| variant | localization cur / prev (mean) | shortest / completed / runs | "
            "change in shortest (a seed: mean +- s.e.) | change in completed | "
            "seeds better / worse (sign test p) | collisions |",
            "|---|---|---|---|---|---|---|",
            f"| defaults | {pct(base['localization_current'])} / "
            f"{pct(base['localization_previous'])} | {base['shortest_path']} / "
            f"{base['completed']} / {base['runs']} | - | - | - | {base['collisions']} |",
        ]
        for a in report["ablations"]:
            lines.append(
                f"| {a['name']}: {a['description']} | {pct(a['localization_current'])} / "
                f"{pct(a['localization_previous'])} | {a['shortest_path']} / {a['completed']} / "
                f"{a['runs']} | {_change(a)} | {_signed(a.get('completed_change'))} | "
                f"{a.get('seeds_better', '-')} / {a.get('seeds_worse', '-')}"
                f"{_p(a.get('sign_test_p'))} | {a['collisions']} |"
            )
        lines.append("")
    lines += ["## Protocol", "", _PROTOCOL, ""]
    return "\n".join(lines)


#: the alt text and one-line caption of each figure `write_figures` may write
FIGURE_CAPTIONS = {
    "localization.png": (
        "localization on test data",
        "Localization on held-out test data (cf. the paper's Fig. 5): true room (grey line), "
        "predicted room (dots, mistakes as crosses); current room above, previous below.",
    ),
    "trajectories.png": (
        "closed-loop runs",
        "Closed-loop runs of RC-HC (cf. Figs. 6 and 7): a colour each, from start (circle) to "
        "end (cross), faint to solid as time goes on.",
    ),
    "kidnapping.png": (
        "a kidnapping run",
        "A kidnapping run (cf. Fig. 6c): soon after its new goal the robot is taken and put "
        "down in another room (triangles), from where it has to find the goal.",
    ),
    "kidnap_recovery.png": (
        "recovery times after a kidnap",
        "After each kidnap: the share of runs whose predicted current room is right again "
        "(left) and whose goal is reached (right) within a given time, per protocol.",
    ),
}


def _figure_lines(names: Sequence[str]) -> list[str]:
    """The report's figures section: each figure the run wrote, with its caption."""
    if not names:
        return []
    out = ["## Figures", ""]
    for name in names:
        alt, caption = FIGURE_CAPTIONS.get(name, (name, name))
        out += [f"![{alt}]({name})", "", f"*{caption}*", ""]
    return out


def _change(a: dict[str, Any]) -> str:
    """'+5 (+0.21 +- 0.30)': an ablation's total change in shortest paths, and a seed."""
    total = f"{a.get('shortest_path_change', 0):+d}"
    if a.get("shortest_path_change_se") is None:
        return total
    return f"{total} ({a['shortest_path_change_mean']:+.2f} +- {a['shortest_path_change_se']:.2f})"


def _signed(v: int | None) -> str:
    return "-" if v is None else f"{v:+d}"


def _p(p: float | None) -> str:
    return "" if p is None else f" (p {p:.2g})"


_PROTOCOL = (
    "Each closed-loop robot starts at a random pose in a random goal room and first makes a "
    "warm-up segment to another goal room, which is not scored (the slow localization reservoir "
    "needs ~1,000 control steps): the supervisor drives it and its 150 steps in the goal room "
    "while the controller only listens (its reservoirs run, its commands are ignored). After "
    "reaching a goal room a robot keeps the goal for 150 steps (or until it leaves the room "
    "again), then a new goal room is drawn; every such segment, from that goal room, is one run, "
    "driven by the controller. A robot whose run times out starts afresh by the same rule (a "
    "random pose in a random goal room, zeroed reservoir states, a new warm-up), so every run "
    "starts in a goal room. Completion: the goal room is reached within 3x the doorway path "
    "length at 70 % top speed + 20 s. Shortest path: the rooms visited form a shortest path of "
    "the door graph. Kidnapping: 30 steps after a new goal, the robot is moved to a random pose "
    "in another room: protocol paper, another goal room, neither the goal nor the one the run "
    "began in (Fig. 6c); protocol random, any room but its current one and the goal."
)


#: the figures `write_figures` may write, and the files of a finished reproduction's report
FIGURES = ("localization.png", "trajectories.png", "kidnapping.png", "kidnap_recovery.png")
REPORT_FILES = ("report.json", "report.md")


def write_figures(out: Path, world: World, model: RCHC, raw: dict[str, Any]) -> list[str]:
    """Fig. 5 (localization trace), Fig. 6/7 (trajectories), Fig. 6c (kidnapping)."""
    from rcnav.experiment import plots

    names = []
    if "loc_trace" in raw:
        plots.save_figure(
            plots.localization_figure(world, raw["loc_trace"]), out / "localization.png"
        )
        names.append("localization.png")
    nav: ClosedLoopResult = raw["navigation"]
    plots.save_figure(
        plots.runs_figure(world, nav, "RC-HC closed-loop runs"), out / "trajectories.png"
    )
    names.append("trajectories.png")
    kid = {p: r for p, r in raw.get("kidnapping", {}).items() if r.runs}
    if kid:
        shown = kid.get("paper") or next(iter(kid.values()))
        plots.save_figure(plots.kidnap_figure(world, shown), out / "kidnapping.png")
        plots.save_figure(plots.kidnap_recovery_figure(kid), out / "kidnap_recovery.png")
        names += ["kidnapping.png", "kidnap_recovery.png"]
    return names
