"""Train Stable-Baselines3 PPO for the target on the batched vector env, for a fixed wall time.

    python examples/sb3_ppo_target.py --seconds 60 --num-envs 64

The target learns to evade the scripted hunters (covert encirclement and greedy pursuit) with
the reward of ``CovertHuntTarget-v0``. Prints the mean episode return (over the last 100
finished episodes) every 5 s, and env-steps per second of the whole training loop.
"""

from __future__ import annotations

import argparse
import time

import numpy as np
import torch
from stable_baselines3 import PPO
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.vec_env import VecMonitor

from covert_hunt.env.sb3 import SB3VecEnv
from covert_hunt.env.vector import TargetVectorEnv


class _Clock(BaseCallback):
    """Stops training after ``seconds``; prints the return every ``every`` seconds."""

    def __init__(self, seconds: float, every: float = 5.0):
        super().__init__()
        self.seconds, self.every = seconds, every
        self.start = time.perf_counter()
        self.shown = 0.0

    def _on_rollout_end(self) -> None:
        returns = [ep["r"] for ep in self.model.ep_info_buffer]
        elapsed = time.perf_counter() - self.start
        if returns and elapsed - self.shown >= self.every:
            self.shown = elapsed
            print(f"{elapsed:6.1f} s  {self.num_timesteps:8d} steps  mean return {np.mean(returns):7.2f} "
                  f"over {len(returns)} episodes")

    def _on_step(self) -> bool:
        return time.perf_counter() - self.start < self.seconds


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=60.0, help="training wall time")
    parser.add_argument("--num-envs", type=int, default=64, help="episodes simulated side by side")
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    torch.set_num_threads(1)  # the simulator's kernel takes the cores; PPO's small MLP needs one
    env = VecMonitor(SB3VecEnv(TargetVectorEnv(num_envs=args.num_envs)))
    env.seed(args.seed)
    model = PPO("MlpPolicy", env, n_steps=max(2048 // args.num_envs, 8), batch_size=256, seed=args.seed,
                device="cpu", verbose=0)
    clock = _Clock(args.seconds)
    model.learn(total_timesteps=10**9, callback=clock)
    elapsed = time.perf_counter() - clock.start
    returns = [ep["r"] for ep in model.ep_info_buffer]
    print(f"trained {model.num_timesteps} env-steps in {elapsed:.0f} s ({model.num_timesteps / elapsed:,.0f} "
          f"env-steps/s); mean return of the last {len(returns)} episodes {np.mean(returns):.2f}")


if __name__ == "__main__":
    main()
