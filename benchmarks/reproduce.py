"""Stage timings of `rcnav reproduce` for a world (default e1; pass e2 or a path as argv[1]).

Last line: JSON {"world": ..., "wall_s": ..., "stages": {...}, "shortest_path": ..., ...}.
"""

import json
import sys
import tempfile
import time

from rcnav.pipeline import ExperimentConfig, reproduce
from rcnav.world import load_world


def main() -> None:
    world = load_world(sys.argv[1] if len(sys.argv) > 1 else "e1")
    reproduce(world, tempfile.mkdtemp(), ExperimentConfig.quick(), figures=False)  # JIT warm-up
    t0 = time.perf_counter()
    with tempfile.TemporaryDirectory() as out:
        rep = reproduce(world, out, ExperimentConfig())
    wall = time.perf_counter() - t0
    nav = rep["navigation"]
    print(
        json.dumps(
            {
                "world": world.name,
                "wall_s": wall,
                "stages": rep["timings"],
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
