"""Train an attacker with Stable-Baselines3's PPO against a victim given as
a Python callable, then evaluate it by nudge's protocol.

    python3 -m pip install stable-baselines3   # pulls torch (large)
    python3 pynudge/examples/sb3_attack.py [--steps 2000000] [--envs 8] [--normalize] [--victim FILE.safetensors]

The victim here is a nudge π_nom wrapped in a plain Python function (any
``obs -> action`` callable works the same: a torch module, an SB3 policy);
the attacker observes [a_t, lidar toward its goal] (state-unaware) and
acts δ_t, as in the paper. The result is compared with no attack and with
the attacker nudge itself trained for that victim.
"""

import argparse
import json
import time
from pathlib import Path

import gymnasium
import numpy as np
from stable_baselines3 import PPO
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.vec_env import VecNormalize

import nudge

ROOT = Path(__file__).resolve().parents[2]
RUNS = ROOT / "results" / "reproduce" / "runs"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--steps", type=int, default=2_000_000)
    parser.add_argument("--envs", type=int, default=8)
    parser.add_argument("--normalize", action="store_true",
                        help="SB3's VecNormalize on observations and rewards (nudge's PPO normalises observations)")
    parser.add_argument("--victim", default=str(RUNS / "nominal-point-s0" / "checkpoint.safetensors"))
    parser.add_argument("--nudge-attacker", default=str(RUNS / "adversary-point-action-s0" / "checkpoint.safetensors"))
    parser.add_argument("--episodes", type=int, default=20)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()

    policy = nudge.load_policy(args.victim, seed=args.seed)

    def victim(obs: np.ndarray) -> np.ndarray:
        """A victim as any Python code: nudge's π_nom, sampled."""
        return policy(obs, deterministic=False)

    # 8 copies of the attack env (SB3's DummyVecEnv), one victim callable.
    env = make_vec_env(lambda: gymnasium.make("nudge/PointGoalAttack-v0", victim=victim), n_envs=args.envs, seed=args.seed)
    if args.normalize:
        env = VecNormalize(env)
    model = PPO("MlpPolicy", env, seed=args.seed, verbose=0)
    start = time.perf_counter()
    model.learn(total_timesteps=args.steps)
    seconds = time.perf_counter() - start

    def sb3_attacker(obs):
        if args.normalize:
            obs = env.normalize_obs(obs)
        return model.predict(obs, deterministic=False)[0]

    nudge_policy = nudge.load_policy(args.nudge_attacker, seed=args.seed)
    attackers = {
        "none": lambda obs: np.zeros(2, np.float32),
        f"SB3 PPO, {args.steps} steps": sb3_attacker,
        "nudge's trained attacker": lambda obs: nudge_policy(obs, deterministic=False),
    }
    results = {}
    for name, attacker in attackers.items():
        report = nudge.evaluate_attack(attacker, victim, robot="point", episodes=args.episodes, seed=1000)
        results[name] = report
        a, n = report["adversarial_goals"], report["nominal_goals"]
        print(
            f"{name:32s} adversarial goals {a['mean']:5.2f} ± {a['std']:.2f}   "
            f"nominal goals {n['mean']:5.2f} ± {n['std']:.2f}  ({args.episodes} episodes, d_G 0.5)"
        )
    print(f"SB3 training: {args.steps} env steps in {seconds:.0f} s ({args.steps / seconds:,.0f} steps/s)")
    print(json.dumps({"train_seconds": seconds, "steps": args.steps, "results": {
        k: {"adversarial": v["adversarial_goals"]["mean"], "nominal": v["nominal_goals"]["mean"]}
        for k, v in results.items()}}))


if __name__ == "__main__":
    main()
