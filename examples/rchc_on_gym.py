"""RC-HC as a policy on the Gymnasium vector env against the closed-loop evaluation.

Usage: python examples/rchc_on_gym.py MODEL_DIR [--world e1] [--runs 160] [--envs 16] [--seed 0]

MODEL_DIR holds a trained model.npz (`rcnav reproduce --world e1 --out MODEL_DIR`). Drives
`--runs` episodes of `RoomNavVectorEnv(start="warmup")` with `RCHCPolicy`, and `--runs` scored
runs of `rcnav.experiment.closed_loop.closed_loop` with the same model, and prints one JSON line
with both completion rates.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np

from rcnav.env.world import load_world
from rcnav.experiment.closed_loop import closed_loop
from rcnav.gym.policy import RCHCPolicy
from rcnav.gym.vector import RoomNavVectorEnv
from rcnav.rchc.model import RCHC


def on_gym(model: RCHC, runs: int, n_envs: int, seed: int) -> dict:
    """Episodes completed by RC-HC on the vector env with the supervisor warm-up start."""
    envs = RoomNavVectorEnv(n_envs, world=model.world, start="warmup")
    policy = RCHCPolicy(model, n_envs)
    obs, info = envs.reset(seed=seed)
    ended: list[bool] = []
    collisions = 0
    while len(ended) < runs:
        obs, _, term, trunc, info = envs.step(policy.act(obs, info))
        for i in np.flatnonzero(term | trunc):
            ended.append(bool(term[i]))
            collisions += int(envs.core.state.collisions[i])
    ended = ended[:runs]
    return {"runs": len(ended), "completed": int(sum(ended)), "collisions": collisions}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("model_dir", type=Path)
    ap.add_argument("--world", default="e1")
    ap.add_argument("--runs", type=int, default=160)
    ap.add_argument("--envs", type=int, default=16)
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    world = load_world(args.world)
    model = RCHC.load(args.model_dir / "model.npz", world)
    t0 = time.perf_counter()
    gym_result = on_gym(model, args.runs, args.envs, args.seed)
    t1 = time.perf_counter()
    ev = closed_loop(model, args.runs, seed=args.seed, n_robots=args.envs).summary()
    t2 = time.perf_counter()
    out = {
        "gym": {**gym_result, "seconds": round(t1 - t0, 1)},
        "closed_loop": {
            "runs": ev["runs"],
            "completed": ev["completed"],
            "collisions": ev["collisions"],
            "seconds": round(t2 - t1, 1),
        },
        "world": args.world,
        "envs": args.envs,
        "seed": args.seed,
    }
    print(json.dumps(out))


if __name__ == "__main__":
    main()
