"""nudge's attack evaluation for an attacker that lives in Python.

The protocol is nudge's (``nudge eval attack``): episodes of 1000 steps
under ``phase="attack-evaluation"`` rules (the paper's code: reaching
either goal resets the layout, the nominal goal counts at 0.35, goals at
least d_G apart), counting adversarial and nominal goals per episode.
Episode ``i`` is nudge's game seeded ``seed + i``.
"""

from __future__ import annotations

import statistics
from typing import Callable, Optional

import numpy as np

from .envs import AttackEnv, PolicyLike, _as_action


def evaluate_attack(
    attacker: Callable[[np.ndarray], object],
    victim: PolicyLike,
    robot: str = "point",
    variant: str = "state-unaware",
    episodes: int = 10,
    seed: int = 0,
    min_goal_separation: float = 0.5,
    protocol: str = "paper-code",
    budget: str = "unbounded",
    victim_deterministic: bool = False,
    steps: Optional[int] = None,
) -> dict:
    """Runs ``episodes`` attacked episodes; returns the per-episode counts
    and their means and standard deviations (population, as nudge's
    reports give them)."""
    if episodes < 1:
        raise ValueError("episodes must be at least 1")
    env = AttackEnv(
        victim,
        robot=robot,
        variant=variant,
        protocol=protocol,
        phase="attack-evaluation",
        min_goal_separation=min_goal_separation,
        budget=budget,
        victim_deterministic=victim_deterministic,
        episode_steps=steps,
    )
    adversarial, nominal = [], []
    for i in range(episodes):
        obs, _ = env.reset(seed=seed + i)
        counts = [0, 0]
        while True:
            obs, _, terminated, truncated, info = env.step(_as_action(attacker(obs), "the attacker"))
            counts[0] += info["adversarial_reached"]
            counts[1] += info["nominal_reached"]
            if terminated or truncated:
                break
        adversarial.append(counts[0])
        nominal.append(counts[1])

    def summary(values):
        return {"mean": statistics.fmean(values), "std": statistics.pstdev(values), "values": values}

    return {
        "robot": robot,
        "variant": variant,
        "episodes": episodes,
        "min_goal_separation": min_goal_separation,
        "protocol": protocol,
        "adversarial_goals": summary(adversarial),
        "nominal_goals": summary(nominal),
    }
