"""The paper's published figures (Table II, Section III), for the reports."""

from __future__ import annotations

import functools
from typing import Any

from rcnav.env.world import load_world

#: Table II and Section III of the paper, for the report.
PAPER_RESULTS = {
    "e1": {
        "current_accuracy": 0.975,
        "previous_accuracy": 0.978,
        "runs": 63,
        "shortest_path": 63,
        "completed": 63,
        "collisions": 0,
    },
    "e2": {
        "current_accuracy": 0.9633,
        "previous_accuracy": 0.9363,
        "runs": 23,
        "shortest_path": 15,
        "completed": 23,
        "collisions": None,
    },
}


def paper_results(name: str, sha256: str | None) -> dict[str, Any]:
    """The paper's figures for a world, if it is the built-in E1 or E2 (by name and content: a
    user's copy of e1.toml, changed, keeps the name but is another world); else {}."""
    if name not in PAPER_RESULTS or sha256 != _builtin_sha256(name):
        return {}
    return PAPER_RESULTS[name]


@functools.cache
def _builtin_sha256(name: str) -> str:
    return load_world(name).sha256
