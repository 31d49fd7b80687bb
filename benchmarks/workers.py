"""Recordings and evaluation drives of one seed on 1 process against N (default: every core).

Usage: python benchmarks/workers.py [WORLD] [REPEATS] [N]  (default e1, 3, all cores). The
seed is trained once; then, alternating between 1 and N workers, it is trained again (the
recording stage is timed) and its closed-loop drives (navigation, oracle rooms, kidnapping)
run. The results must agree.
Last line: JSON {"world", "workers", "repeats", "datasets_s": {...}, "evaluate_s": {...},
"speedup": {...}, "identical": bool}, medians in seconds.
"""

import json
import statistics
import sys
import time

from rcnav.env.world import load_world
from rcnav.experiment.config import ExperimentConfig
from rcnav.experiment.evaluation import evaluate
from rcnav.experiment.training import train
from rcnav.parallel import available_cores


def main() -> None:
    world = load_world(sys.argv[1] if len(sys.argv) > 1 else "e1")
    repeats = int(sys.argv[2]) if len(sys.argv) > 2 else 3
    n = int(sys.argv[3]) if len(sys.argv) > 3 else available_cores()
    cfg = ExperimentConfig()
    train(world, ExperimentConfig.quick(), workers=1)  # JIT warm-up
    tr = train(world, cfg, workers=n)
    data_s: dict[int, list[float]] = {1: [], n: []}
    eval_s: dict[int, list[float]] = {1: [], n: []}
    reports: dict[int, str] = {}
    for _ in range(repeats):
        for w in (1, n):
            data_s[w].append(train(world, cfg, workers=w).timings["datasets"])
            t = time.perf_counter()
            rep, _ = evaluate(tr.model, cfg, None, seed=0, workers=w)
            eval_s[w].append(time.perf_counter() - t)
            rep.pop("timings")
            reports[w] = json.dumps(rep, sort_keys=True)
    med = {
        k: {str(w): statistics.median(v) for w, v in d.items()}
        for k, d in (("datasets_s", data_s), ("evaluate_s", eval_s))
    }
    print(
        json.dumps(
            {
                "world": world.name,
                "workers": n,
                "repeats": repeats,
                **med,
                "speedup": {k: v["1"] / v[str(n)] for k, v in med.items()},
                "identical": reports[1] == reports[n],
            }
        )
    )


if __name__ == "__main__":
    main()
