"""Stage timings of `rcnav reproduce` for a world (default e1; pass e2 or a path as argv[1]).

Last line: JSON {"world": ..., "wall_s": ..., "stages": {...}, "reference_s": [...],
"shortest_path": ..., ...}. `reference_s`: a fixed yardstick (100,000 supervisor samples in E1,
32 robots) timed just before and just after, to compare runs on machines of varying speed.
"""

import json
import sys
import tempfile
import time

from rcnav.datasets import record
from rcnav.pipeline import ExperimentConfig, reproduce
from rcnav.world import load_world


def reference() -> float:
    """Seconds for 100,000 supervisor samples in E1 (32 robots, seed 99)."""
    t = time.perf_counter()
    record(load_world("e1"), 100_000, n_robots=32, seed=99)
    return time.perf_counter() - t


def main() -> None:
    world = load_world(sys.argv[1] if len(sys.argv) > 1 else "e1")
    reproduce(world, tempfile.mkdtemp(), ExperimentConfig.quick(), figures=False)  # JIT warm-up
    before = reference()
    t0 = time.perf_counter()
    with tempfile.TemporaryDirectory() as out:
        rep = reproduce(world, out, ExperimentConfig())
    wall = time.perf_counter() - t0
    after = reference()
    nav = rep["navigation"]
    print(
        json.dumps(
            {
                "world": world.name,
                "wall_s": wall,
                "stages": rep["timings"],
                "reference_s": [before, after],
                "localization_current": rep["localization"]["current_accuracy"],
                "localization_previous": rep["localization"]["previous_accuracy"],
                "shortest_path": nav["shortest_path"],
                "completed": nav["completed"],
                "runs": nav["runs"],
                "collisions": nav["collisions"],
            }
        )
    )


if __name__ == "__main__":
    main()
