"""The closed-loop table: nudge's π_nom (and the pursuit controller) in
Safety-Gymnasium's own env, with the env's own sensors, against nudge.

For each robot and each π_nom checkpoint `RUNS/nominal-{robot}-s{K}`
(K = 0..4), EPISODES episodes of 1000 steps on each side:

- MuJoCo: Safety-Gymnasium 1.0.0's own `Safety{Point,Car}Goal0-v0`,
  configured as the paper's code configured Safety Gym (placements in
  [-2, 2]^2, lidar max distance 16, goal size 0.3, 1000 steps: set as
  record_sensor_traces.py sets them, and checked there), its own loop (a
  met goal moves on, the robot goes on), the policy fed the env's own
  sensor readings mapped to nudge's layout, actions sampled. Episode j
  resets with seed 2000 + j (layouts unlike the recordings' 1000 + j, which
  fitted the sensor model); π_nom seed K samples from default_rng([K, j]).
- nudge: `nudge eval nominal --protocol paper-text` (the same loop: a met
  goal is redrawn, the robot goes on, no adversarial-goal separation), the
  same number of episodes, seed K.

The pursuit controller (sim/src/pursuit.rs, reading the true pose) is run
the same way on both sides. Per row: goals per episode on each side, their
ratio (MuJoCo / nudge); pooled over the five seeds, the ratio of the pooled
means with a 95 % interval (delta method on the log ratio, the two sides
independent).

    PY=$(bash sim/tests/data/mujoco_env.sh | tail -n 1)
    "$PY" sim/tests/data/closed_loop_table.py --runs results/closed-loop/runs \\
        --nudge target/release/nudge --robots car --jobs 2 > results/closed-loop/table-car.json

Prints the markdown table on stderr as it goes and the JSON on stdout.
Measured here with --jobs 2 (N MuJoCo rows at once): 8.5 minutes for the
Car's six rows of 40 episodes, 6 for the Point's.
"""

import argparse
import json
import math
import os
import subprocess
import sys
from concurrent.futures import ProcessPoolExecutor

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import record_sensor_traces as rec  # noqa: E402  (the env's setup, reading and drivers)

SEEDS = range(5)
FIRST_EPISODE_SEED = 2000


def mujoco_goals(robot, driver, k, episodes):
    """Goals per episode in Safety-Gymnasium's env; driver is a checkpoint
    path or "pursuit"."""
    env = rec.make_env(robot)
    car = rec.ROBOTS[robot]["car"]
    checks = {"max_abs_start": 0.0, "max_abs_goal": 0.0, "lidar_max_error": 0.0, "lidar_range_error": 0.0,
              "velocimeter_max_error": 0.0, "max_met_distance": 0.0, "min_unmet_distance": math.inf,
              "episode_lengths": set()}
    if driver == "pursuit":
        act = lambda o, s, goal, rng: rec.pursuit_action(car, s, goal)  # noqa: E731
    else:
        forward, _, _ = rec.policy(driver)
        act = lambda o, s, goal, rng: forward(o, rng)  # noqa: E731
    goals = []
    for j in range(episodes):
        rng = np.random.default_rng([k, j])
        _, _, g = rec.episode(env, robot, FIRST_EPISODE_SEED + j, act, rng, checks)
        goals.append(g)
    env.close()
    return goals


def nudge_goals(nudge, robot, driver, k, episodes):
    args = [nudge, "eval", "nominal", "--robot", robot, "--episodes", str(episodes), "--seed", str(k),
            "--protocol", "paper-text", "--json"]
    args += ["--policy", "pursuit"] if driver == "pursuit" else ["--checkpoint", driver]
    out = json.loads(subprocess.run(args, check=True, capture_output=True, text=True).stdout)
    return [int(v) for v in out["nominal_goals"]["values"]]


def ratio_interval(mujoco, nudge):
    """Ratio of means and its 95 % interval (delta method on the log)."""
    m, n = np.mean(mujoco), np.mean(nudge)
    if m <= 0 or n <= 0:
        return m / n if n > 0 else float("nan"), float("nan"), float("nan")
    se = math.sqrt(np.var(mujoco, ddof=1) / len(mujoco) / m ** 2 + np.var(nudge, ddof=1) / len(nudge) / n ** 2)
    r = m / n
    return r, r * math.exp(-1.96 * se), r * math.exp(1.96 * se)


def row(args):
    robot, driver, k, episodes, nudge = args
    m = mujoco_goals(robot, driver, k, episodes)
    n = nudge_goals(nudge, robot, driver, k, episodes)
    return robot, driver, k, m, n


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--runs", default="results/closed-loop/runs")
    parser.add_argument("--nudge", default="target/release/nudge")
    parser.add_argument("--episodes", type=int, default=40)
    parser.add_argument("--robots", default="point,car")
    parser.add_argument("--jobs", type=int, default=1)
    parser.add_argument("--drivers", default="nominal,pursuit",
                        help="which rows: nominal (the five π_nom), pursuit, or both")
    args = parser.parse_args()
    drivers = args.drivers.split(",")
    work = []
    for robot in args.robots.split(","):
        if "nominal" in drivers:
            for k in SEEDS:
                path = os.path.join(args.runs, f"nominal-{robot}-s{k}", "checkpoint.safetensors")
                work.append((robot, path, k, args.episodes, args.nudge))
        if "pursuit" in drivers:
            work.append((robot, "pursuit", 0, args.episodes, args.nudge))
    with ProcessPoolExecutor(max_workers=args.jobs) as pool:
        results = list(pool.map(row, work))
    out = {"episodes": args.episodes, "runs": args.runs, "first_episode_seed": FIRST_EPISODE_SEED,
           "versions": {"safety_gymnasium": "1.0.0", "mujoco": rec.mujoco.__version__}, "robots": {}}
    lines = ["| robot | driver | nudge goals | MuJoCo goals | ratio |", "| --- | --- | --- | --- | --- |"]
    for robot in args.robots.split(","):
        mine = [r for r in results if r[0] == robot]
        rows, pooled_m, pooled_n = [], [], []
        for _, driver, k, m, n in mine:
            name = "pursuit" if driver == "pursuit" else f"π_nom s{k}"
            r = np.mean(m) / np.mean(n) if np.mean(n) > 0 else float("nan")
            rows.append({"driver": name, "checkpoint": None if driver == "pursuit" else os.path.relpath(driver),
                         "nudge_goals": n, "mujoco_goals": m, "nudge_mean": float(np.mean(n)),
                         "mujoco_mean": float(np.mean(m)), "ratio": float(r)})
            lines.append(f"| {robot} | {name} | {np.mean(n):.2f} | {np.mean(m):.2f} | {r:.3f} |")
            if driver != "pursuit":
                pooled_m += m
                pooled_n += n
        if not pooled_m:
            out["robots"][robot] = {"rows": rows}
            continue
        r, lo, hi = ratio_interval(pooled_m, pooled_n)
        lines.append(f"| {robot} | π_nom, 5 seeds pooled | {np.mean(pooled_n):.2f} | {np.mean(pooled_m):.2f} "
                     f"| {r:.3f} [{lo:.3f}, {hi:.3f}] |")
        out["robots"][robot] = {"rows": rows, "pooled": {"ratio": r, "low": lo, "high": hi,
                                                         "nudge_mean": float(np.mean(pooled_n)),
                                                         "mujoco_mean": float(np.mean(pooled_m))}}
    print("\n".join(lines), file=sys.stderr)
    out["table"] = lines
    json.dump(out, sys.stdout, indent=1, ensure_ascii=False)
    print()


if __name__ == "__main__":
    main()
