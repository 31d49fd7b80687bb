"""The navigation refit after a recovery round: recomputing the round's states against taking the
controller's (argv: world, default e2; samples, default 48,000; repeats, default 3).

A smoke-sized model with the default reservoirs drives one recovery round (16 robots, the
supervisor taking turns); then, in turns, the refit that runs the localization and navigation
reservoirs over the round again and the refit given the states the controller kept on the drive.
Last line: JSON {"world", "samples", "record_s", "refit_recompute_s": [...],
"refit_features_s": [...], "median_ratio", "max_readout_difference", "machine_s": [...]}.
"""

import copy
import json
import statistics
import sys
import time

import numpy as np

from rcnav.env.world import load_world
from rcnav.experiment.config import HANDOVER_WARMUP, ExperimentConfig
from rcnav.experiment.training import ControllerDriver, train
from rcnav.rchc.fitting import NavigationFit
from rcnav.teacher.recording import record

sys.path.insert(0, __file__.rsplit("/", 1)[0])
from reproduce import machine  # noqa: E402


def main() -> None:
    world = load_world(sys.argv[1] if len(sys.argv) > 1 else "e2")
    n = int(sys.argv[2]) if len(sys.argv) > 2 else 48_000
    repeats = int(sys.argv[3]) if len(sys.argv) > 3 else 3
    robots = 16
    if -(-n // robots) <= HANDOVER_WARMUP[1]:
        sys.exit(f"samples: {n} give {robots} robots no controller steps past the warm-up")
    cfg = ExperimentConfig.quick(nav_members=1, recovery_rounds=0)
    base = train(world, cfg)
    machine_before = machine()
    model = base.model
    driver = ControllerDriver(model, robots, tuple(cfg.recovery_steps), 1, keep_features=True)
    t = time.perf_counter()
    data = record(
        world,
        n,
        robots,
        5,
        perturb=False,
        driver=driver,
        mask_driver=True,
        supervisor=cfg.supervisor,
    )
    record_s = time.perf_counter() - t
    features = {data: driver.ctrl.navigation_features()}
    base_fit = NavigationFit(model)  # the base data's sums, as training keeps them
    base_fit.add(base.nav_sets)
    times: dict[str, list[float]] = {"recompute": [], "features": []}
    readouts = {}
    for _ in range(repeats):
        for kind in times:
            fit = copy.deepcopy(base_fit)
            t = time.perf_counter()
            fit.add([data], features if kind == "features" else None)
            fit.solve()
            times[kind].append(time.perf_counter() - t)
            readouts[kind] = fit.model.nav_readout.W_out
    diff = float(np.abs(readouts["recompute"] - readouts["features"]).max())
    med = {k: statistics.median(v) for k, v in times.items()}
    print(
        json.dumps(
            {
                "world": world.name,
                "samples": n,
                "record_s": record_s,
                "refit_recompute_s": times["recompute"],
                "refit_features_s": times["features"],
                "median_ratio": med["recompute"] / med["features"],
                "max_readout_difference": diff,
                "machine_s": [machine_before, machine()],
            }
        )
    )


if __name__ == "__main__":
    main()
