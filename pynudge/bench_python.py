"""Env steps per second from Python: the native vector env at 64 copies
under random actions (one thread), and the single env's per-step cost.

    python3 pynudge/bench_python.py [--envs 64] [--seconds 3] [--rounds 3] [--json]

Prints the median over rounds for each robot.
"""

import argparse
import json
import statistics
import time

import gymnasium
import numpy as np

import nudge  # noqa: F401  (registers the envs)


def vector_rate(robot: str, envs: int, seconds: float) -> float:
    name = {"point": "Point", "car": "Car"}[robot]
    vec = gymnasium.make_vec(f"nudge/{name}Goal-v0", num_envs=envs, vectorization_mode="vector_entry_point")
    vec.reset(seed=0)
    rng = np.random.default_rng(0)
    steps, start = 0, time.perf_counter()
    while True:
        actions = rng.uniform(-1.0, 1.0, (envs, 2)).astype(np.float32)
        vec.step(actions)
        steps += envs
        elapsed = time.perf_counter() - start
        if elapsed >= seconds:
            return steps / elapsed


def single_step_seconds(robot: str, seconds: float) -> tuple:
    """(seconds per step through gymnasium.make's wrappers, through the
    bare env, of the native step alone)."""
    name = {"point": "Point", "car": "Car"}[robot]
    rng = np.random.default_rng(0)
    actions = rng.uniform(-1.0, 1.0, (4096, 2)).astype(np.float32)
    results = []
    wrapped = gymnasium.make(f"nudge/{name}Goal-v0")
    for env in (wrapped, wrapped.unwrapped):
        env.reset(seed=0)
        steps, start = 0, time.perf_counter()
        while time.perf_counter() - start < seconds:
            for a in actions:
                _, _, terminated, truncated, _ = env.step(a)
                if terminated or truncated:
                    env.reset()
            steps += len(actions)
        results.append((time.perf_counter() - start) / steps)
    sim = wrapped.unwrapped.sim
    steps, start = 0, time.perf_counter()
    while time.perf_counter() - start < seconds:
        for a in actions:
            sim.step(a)
        sim.reset(0)
        steps += len(actions)
    results.append((time.perf_counter() - start) / steps)
    return tuple(results)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--envs", type=int, default=64)
    parser.add_argument("--seconds", type=float, default=3.0)
    parser.add_argument("--rounds", type=int, default=3)
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args()
    report = {"envs": args.envs, "rounds": args.rounds}
    for robot in ("point", "car"):
        rates = [vector_rate(robot, args.envs, args.seconds) for _ in range(args.rounds)]
        singles = [single_step_seconds(robot, args.seconds / 3) for _ in range(args.rounds)]
        report[robot] = {
            "vector_env_steps_per_s": statistics.median(rates),
            "single_step_us_make": statistics.median(s[0] for s in singles) * 1e6,
            "single_step_us_bare": statistics.median(s[1] for s in singles) * 1e6,
            "single_step_us_native": statistics.median(s[2] for s in singles) * 1e6,
        }
    if args.json:
        print(json.dumps(report))
    else:
        for robot in ("point", "car"):
            r = report[robot]
            print(
                f"{robot}: vector env ({args.envs} copies, random actions, one thread) "
                f"{r['vector_env_steps_per_s']:,.0f} env steps/s; single env step "
                f"{r['single_step_us_make']:.1f} µs through gymnasium.make, "
                f"{r['single_step_us_bare']:.1f} µs bare, {r['single_step_us_native']:.1f} µs native "
                f"(median of {args.rounds})"
            )


if __name__ == "__main__":
    main()
