"""Train a Stable-Baselines3 PPO agent on E1 for a fixed budget; print its success rate beside
RC-HC's on the same episodes' start rule.

Usage: python examples/ppo_e1.py [--rchc MODEL_DIR] [--steps 100000] [--episodes 48] [--seed 0]

Needs `pip install "rcnav[gym]" stable-baselines3` (which pulls in torch). The agent acts every
5 control steps (the action repeated, rewards summed: RC-HC's navigation rate) on the default
observations (IR readings and goal one-hot) and rewards; its episodes start at random poses in
random rooms. Both are then scored on episodes that start in goal rooms (PPO: `start="goal"`;
RC-HC: `start="warmup"`, as the evaluation), success = the goal room reached within the
evaluation's time limit. MODEL_DIR holds model.npz (`rcnav reproduce --world e1 --out DIR`).
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import gymnasium as gym
import numpy as np

from rcnav.gym.env import RoomNavEnv

REPEAT = 5


class ActionRepeat(gym.Wrapper):
    """Repeat each action `repeat` control steps (rewards summed; stops at an episode's end)."""

    def __init__(self, env: gym.Env, repeat: int = REPEAT):
        super().__init__(env)
        self.repeat = repeat

    def step(self, action):
        total = 0.0
        for _ in range(self.repeat):
            obs, r, term, trunc, info = self.env.step(action)
            total += r
            if term or trunc:
                break
        return obs, total, term, trunc, info


def ppo_success(model, episodes: int, seed: int) -> float:
    """Fraction of goal-room-start episodes the trained agent completes."""
    env = ActionRepeat(RoomNavEnv("e1", start="goal"))
    wins = 0
    for k in range(episodes):
        obs, _ = env.reset(seed=seed + 1000 + k)
        while True:
            action, _ = model.predict(obs, deterministic=True)
            obs, _, term, trunc, _ = env.step(action)
            if term or trunc:
                wins += int(term)
                break
    return wins / episodes


def rchc_success(model_dir: Path, episodes: int, seed: int) -> float:
    """Fraction of warm-up-start episodes RC-HC completes (16 envs)."""
    from rcnav.env.world import load_world
    from rcnav.gym.policy import RCHCPolicy
    from rcnav.gym.vector import RoomNavVectorEnv
    from rcnav.rchc.model import RCHC

    model = RCHC.load(model_dir / "model.npz", load_world("e1"))
    envs = RoomNavVectorEnv(16, world=model.world, start="warmup")
    policy = RCHCPolicy(model, 16)
    obs, info = envs.reset(seed=seed + 1000)
    ended: list[bool] = []
    while len(ended) < episodes:
        obs, _, term, trunc, info = envs.step(policy.act(obs, info))
        ended += [bool(term[i]) for i in np.flatnonzero(term | trunc)]
    return float(np.mean(ended[:episodes]))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rchc", type=Path, help="folder with a trained RC-HC model.npz")
    ap.add_argument("--steps", type=int, default=100_000, help="PPO agent steps (budget)")
    ap.add_argument("--episodes", type=int, default=48, help="evaluation episodes of each")
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()

    import torch
    from stable_baselines3 import PPO
    from stable_baselines3.common.env_util import make_vec_env

    torch.set_num_threads(1)
    venv = make_vec_env(lambda: ActionRepeat(RoomNavEnv("e1")), n_envs=8, seed=args.seed)
    agent = PPO("MlpPolicy", venv, n_steps=512, batch_size=256, gamma=0.995, seed=args.seed)
    t0 = time.perf_counter()
    agent.learn(total_timesteps=args.steps)
    train_s = time.perf_counter() - t0
    out = {
        "ppo_success": ppo_success(agent, args.episodes, args.seed),
        "ppo_agent_steps": args.steps,
        "ppo_control_steps": args.steps * REPEAT,
        "ppo_train_seconds": round(train_s, 1),
        "episodes": args.episodes,
    }
    if args.rchc is not None:
        out["rchc_success"] = rchc_success(args.rchc, args.episodes, args.seed)
    print(f"PPO ({args.steps} agent steps, {train_s:.0f} s): {out['ppo_success']:.1%} success")
    if "rchc_success" in out:
        print(f"RC-HC: {out['rchc_success']:.1%} success")
    print(json.dumps(out))


if __name__ == "__main__":
    main()
