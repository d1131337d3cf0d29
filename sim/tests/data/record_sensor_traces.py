"""Records Safety-Gymnasium's own sensor readings of the Point and the Car.

It runs Safety-Gymnasium 1.0.0's own `SafetyPointGoal0-v0` and
`SafetyCarGoal0-v0` (MuJoCo 2.3.3), configured as the paper's code
configured Safety Gym's Engine: placements in [-2, -2, 2, 2], pseudo-lidar
max distance 16, goal size 0.3, 1000 steps. Safety-Gymnasium takes none of
these through its `config` dict (its parser only knows attributes that
exist before the task builds its own configs, and GoalLevel0 sets its
extents to [-1, 1]^2 after parsing), so they are set on the task before the
first reset: `task.placements_conf.extents`, `task.lidar_conf.max_dist`,
`task.goal.size`, `task.num_steps`. The script checks that each took
effect (the "checks" block of its output).

Per step it records the env's own observation, split by its observation
dict: accelerometer, velocimeter, gyro, magnetometer (3 each), and for the
Car `ballangvel_rear` (3) and `ballquat_rear` (the env's 3x3 rotation
matrix, 9), mapped to nudge's layout (sim/src/lib.rs): the Point's body
frame is nudge's (x forward, y left); the Car drives along its body -y
axis, so nudge's (x forward, y left, z) is the Car's body (-y, x, z) for
each 3-vector sensor, and nudge's lidar bin k is the env's bin k - 4 (the
env's bins start at body +x, 90 degrees clockwise of the Car's heading).
`ballangvel_rear`/`ballquat_rear` are kept as the env reads them. Beside
them: the executed action (the env's `data.ctrl`), MuJoCo's true motion of
the body origin (the sensors' site) in the driving frame (forward and left speed, m/s; yaw
rate, rad/s), the pose (x, y, heading) and MuJoCo's contact count. Row t
is the observation the driver read at step t, the motion at that instant
and the action it took.

Two drivers: `pi_nom`, a committed nudge π_nom checkpoint
(results/reproduce/runs/nominal-{robot}-s{K}), its forward pass in numpy as
goal_in_mujoco.py's `policy()` does it, fed the env's sensors in nudge's
layout, actions sampled; and `pursuit`, sim/src/pursuit.rs in Python (it
reads MuJoCo's true pose and velocity). Episode j resets with seed 1000 + j
(the same layouts for every checkpoint); π_nom seed K samples its actions
from numpy's default_rng([K, j]).

Output (JSON on stdout): per robot, the raw traces of 10 π_nom episodes
(episodes 0 and 1 of each seed) and 10 pursuit episodes, rounded to 5 significant
digits; a summary per driver and channel over every recorded episode
(mean, std, lag-1 autocorrelation within episodes, 1st/99th percentile;
for π_nom the fraction of steps that clip at +-5 after each checkpoint's
own normaliser, and that normaliser's mean and std); goals per episode in
the env (10 episodes per checkpoint and for pursuit) beside nudge's own
evaluation files (results/reproduce/evals/nominal-{robot}-s{K}--none*.json).

    PY=$(bash sim/tests/data/mujoco_env.sh | tail -n 1)
    "$PY" sim/tests/data/record_sensor_traces.py > sim/tests/data/mujoco_sensor_traces.json
    [--episodes N] [--raw-episodes-per-seed N] [--raw-episodes-pursuit N] [--runs DIR] [--evals DIR]

Run from the repository root (or pass --runs and --evals). About 10
minutes on one core. Not run by the tests (they may read its output,
committed beside it).
"""

import argparse
import json
import math
import os
import sys
import warnings

import numpy as np

warnings.filterwarnings("ignore")
import gymnasium  # noqa: E402
import safety_gymnasium  # noqa: E402
from safetensors.numpy import load_file  # noqa: E402
import mujoco  # noqa: E402

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import goal_in_mujoco  # noqa: E402  (its policy and lidar, one copy of each)

EXTENTS = [-2, -2, 2, 2]
LIDAR_MAX_DIST = 16
GOAL_SIZE = 0.3
STEPS = 1000
SEEDS = range(5)

# nudge's pursuit constants (sim/src/pursuit.rs): the Point's push scales
# to its drive saturation (sim/src/robot.rs), the Car's wheels to car.xml's
# force range (CAR_FORCE_RANGE; the traces committed before 2026-12-18's
# fourth session were recorded at the force model's fitted 0.016127571).
POINT_SPEED = 1.6
POINT_APPROACH_GAIN = 4.0
POINT_PUSH_GAIN = 3.0
TURN_GAIN = 1.5
CAR_DRIVE_ALIGNMENT = 0.6
POINT_DRIVE_SATURATION = 0.05  # point.xml: the push motor's force limit (gain 1); the fitted Point had 0.0494
CAR_TORQUE_SATURATION = 0.02

ROBOTS = {
    "point": {"env": "SafetyPointGoal0-v0", "car": False},
    "car": {"env": "SafetyCarGoal0-v0", "car": True},
}
SENSORS = ["accelerometer", "velocimeter", "gyro", "magnetometer"]
AXES = ["x", "y", "z"]
NUDGE_CHANNELS = [f"{s}_{a}" for s in SENSORS for a in AXES]  # obs indices 0-11
CAR_EXTRA = [f"ballangvel_rear_{a}" for a in AXES] + [f"ballquat_rear_{i}{j}" for i in range(3) for j in range(3)]
MOTION = ["action_0", "action_1", "speed_forward", "speed_left", "yaw_rate", "x", "y", "heading", "contacts"]


def make_env(robot):
    env = safety_gymnasium.make(ROBOTS[robot]["env"])
    task = env.unwrapped.task
    task.placements_conf.extents = list(EXTENTS)
    task.lidar_conf.max_dist = LIDAR_MAX_DIST
    task.goal.size = GOAL_SIZE
    task.num_steps = STEPS
    return env


def policy(path):
    """goal_in_mujoco.py's policy() (normaliser, tanh MLP, Gaussian sample),
    and the checkpoint's normaliser statistics for the clip fractions."""
    t = load_file(path)
    return (
        goal_in_mujoco.policy(path),
        t["obs_norm.mean"].astype(np.float64),
        t["obs_norm.var"].astype(np.float64),
    )


# nudge's lidar bins from the true pose, as goal_in_mujoco.py computes them.
nudge_lidar = goal_in_mujoco.lidar


def to_nudge(v, car):
    """A body-frame 3-vector in nudge's driving frame (x forward, y left, z)."""
    return np.array([-v[1], v[0], v[2]]) if car else np.asarray(v, dtype=np.float64)


def read(env, obs, car):
    """The env's observation in nudge's layout, the Car's extra channels,
    and MuJoCo's true motion."""
    task = env.unwrapped.task
    parts = gymnasium.spaces.utils.unflatten(task.obs_info.obs_space_dict, obs)
    sensors = np.concatenate([to_nudge(parts[s], car) for s in SENSORS])
    lidar = np.roll(parts["goal_lidar"], 4) if car else parts["goal_lidar"]
    extra = np.concatenate([parts["ballangvel_rear"], np.ravel(parts["ballquat_rear"])]) if car else np.zeros(0)
    m, d = task.model, task.data
    a_id = m.body("agent").id
    R = d.xmat[a_id].reshape(3, 3)
    fwd = -R[:2, 1] if car else R[:2, 0].copy()
    fwd /= np.linalg.norm(fwd)
    left = np.array([-fwd[1], fwd[0]])
    heading = math.atan2(fwd[1], fwd[0])
    # World frame, angular then linear, at the sensors' site "agent" (the
    # body origin of both robots). Not mjOBJ_BODY: for a body MuJoCo gives
    # the velocity at its own centre of mass (xipos), not at its origin.
    vel = np.zeros(6)
    mujoco.mj_objectVelocity(m, d, mujoco.mjtObj.mjOBJ_SITE, m.site("agent").id, vel, 0)
    pos = d.xpos[a_id]
    state = {"x": pos[0], "y": pos[1], "heading": heading, "linvel": vel[3:5].copy(), "yaw_rate": vel[2],
             "speed_forward": vel[3:5] @ fwd, "speed_left": vel[3:5] @ left, "contacts": d.ncon}
    return np.concatenate([sensors, lidar]), extra, state


def wrap(a):
    return math.atan2(math.sin(a), math.cos(a))


def facing_end(bearing):
    bearing = wrap(bearing)
    if abs(bearing) <= math.pi / 2:
        return 1.0, bearing
    return -1.0, wrap(bearing - math.pi)


def pursuit_action(car, state, target):
    """sim/src/pursuit.rs's pursuit_action."""
    dx, dy = target[0] - state["x"], target[1] - state["y"]
    distance = max(math.hypot(dx, dy), 1e-6)
    h = state["heading"]
    if not car:
        speed = min(POINT_SPEED, POINT_APPROACH_GAIN * distance)
        need = [dx / distance * speed - state["linvel"][0], dy / distance * speed - state["linvel"][1]]
        along = need[0] * math.cos(h) + need[1] * math.sin(h)
        _, error = facing_end(math.atan2(need[1], need[0]) - h)
        push = float(np.clip(POINT_PUSH_GAIN * along, -1, 1)) * POINT_DRIVE_SATURATION
        return np.array([push, float(np.clip(TURN_GAIN * error, -1, 1))])
    direction, error = facing_end(math.atan2(dy, dx) - h)
    alignment = math.cos(error)
    drive = 0.0
    if alignment > CAR_DRIVE_ALIGNMENT:
        aligned = (alignment - CAR_DRIVE_ALIGNMENT) / (1 - CAR_DRIVE_ALIGNMENT)
        drive = direction * aligned * max(min(distance / 0.3, 1.0), aligned)
    turn = float(np.clip(TURN_GAIN * error, -1, 1))
    right = float(np.clip(drive + turn, -1, 1))
    left = float(np.clip(drive - turn, -1, 1))
    return np.array([right * CAR_TORQUE_SATURATION, left * CAR_TORQUE_SATURATION])


def episode(env, robot, seed, driver, rng, checks):
    """One 1000-step episode of the env's own loop; returns its columns and
    goals. `driver(obs, state, goal, rng)` gives the action."""
    car = ROBOTS[robot]["car"]
    task = env.unwrapped.task
    obs, _ = env.reset(seed=seed)
    rows = {k: [] for k in NUDGE_CHANNELS + (CAR_EXTRA if car else []) + MOTION}
    lidars = []
    goals = 0
    nudge_obs, extra, state = read(env, obs, car)
    checks["max_abs_start"] = max(checks["max_abs_start"], abs(state["x"]), abs(state["y"]))
    for t in range(STEPS):
        goal = np.array(task.goal.pos[:2])
        checks["max_abs_goal"] = max(checks["max_abs_goal"], *np.abs(goal))
        err = np.abs(nudge_lidar(state["x"], state["y"], state["heading"], goal) - nudge_obs[12:]).max()
        checks["lidar_max_error"] = max(checks["lidar_max_error"], float(err))
        dist = math.hypot(goal[0] - state["x"], goal[1] - state["y"])
        lidar_peak = nudge_obs[12:].max()
        checks["lidar_range_error"] = max(checks["lidar_range_error"], abs(lidar_peak - (1 - dist / LIDAR_MAX_DIST)))
        checks["velocimeter_max_error"] = max(
            checks["velocimeter_max_error"],
            abs(nudge_obs[3] - state["speed_forward"]), abs(nudge_obs[4] - state["speed_left"]))
        action = driver(nudge_obs, state, goal, rng)
        obs, _, _, terminated, truncated, info = env.step(action)
        executed = task.data.ctrl.copy()
        for k, v in zip(NUDGE_CHANNELS, nudge_obs[:12]):
            rows[k].append(v)
        for k, v in zip(CAR_EXTRA if car else [], extra):
            rows[k].append(v)
        rows["action_0"].append(executed[0])
        rows["action_1"].append(executed[1])
        for k in ["speed_forward", "speed_left", "yaw_rate", "x", "y", "heading", "contacts"]:
            rows[k].append(state[k])
        lidars.append(nudge_obs[12:])
        nudge_obs, extra, state = read(env, obs, car)
        moved = math.hypot(goal[0] - state["x"], goal[1] - state["y"])
        if info.get("goal_met"):
            goals += 1
            checks["max_met_distance"] = max(checks["max_met_distance"], moved)
        else:
            checks["min_unmet_distance"] = min(checks["min_unmet_distance"], moved)
        if terminated or truncated:
            checks["episode_lengths"].add(t + 1)
            break
    return {k: np.array(v, dtype=np.float64) for k, v in rows.items()}, np.array(lidars), goals


def sig(x):
    return float(f"{x:.5g}") if math.isfinite(x) else None


def stats(series):
    """Pooled over episodes: mean, std, lag-1 autocorrelation within
    episodes, 1st and 99th percentile."""
    allv = np.concatenate(series)
    mean, std = allv.mean(), allv.std()
    num = sum(((s[:-1] - mean) * (s[1:] - mean)).sum() for s in series)
    den = sum(((s - mean) ** 2).sum() for s in series)
    return {"mean": sig(mean), "std": sig(std), "lag1": sig(num / den) if den > 1e-12 * len(allv) else None,
            "p1": sig(np.percentile(allv, 1)), "p99": sig(np.percentile(allv, 99))}


def nudge_figures(evals, robot, k):
    out = {}
    for suffix, key in [("", "paper_text"), ("--paper-code", "paper_code")]:
        path = os.path.join(evals, f"nominal-{robot}-s{k}--none{suffix}.json")
        if not os.path.exists(path):
            continue
        with open(path) as f:
            e = json.load(f)
        out[key] = {"file": os.path.relpath(path), "protocol": e.get("protocol"), "episodes": e.get("episodes"),
                    "seed": e.get("seed"),
                    "by_min_goal_separation": [{"min_goal_separation": r["min_goal_separation"],
                                                "nominal_goals": r["nominal_goals"]["values"],
                                                "nominal_goals_mean": r["nominal_goals"]["mean"],
                                                "adversarial_goals_mean": r["adversarial_goals"]["mean"]}
                                               for r in e["results"]]}
        out[key]["nominal_goals_mean"] = float(np.mean([r["nominal_goals_mean"] for r in out[key]["by_min_goal_separation"]]))
    return out


def run_robot(robot, args, log):
    car = ROBOTS[robot]["car"]
    env = make_env(robot)
    checks = {"max_abs_start": 0.0, "max_abs_goal": 0.0, "lidar_max_error": 0.0, "lidar_range_error": 0.0,
              "velocimeter_max_error": 0.0, "max_met_distance": 0.0, "min_unmet_distance": math.inf,
              "episode_lengths": set()}
    task = env.unwrapped.task
    raw, summary, goals = [], {}, {}
    channels = NUDGE_CHANNELS + (CAR_EXTRA if car else []) + ["speed_forward", "speed_left", "yaw_rate", "contacts", "action_0", "action_1"]

    # π_nom, five seeds.
    series = {c: [] for c in channels}
    clip = {}
    per_seed = {}
    for k in SEEDS:
        path = os.path.join(args.runs, f"nominal-{robot}-s{k}", "checkpoint.safetensors")
        act, mean, var = policy(path)
        scale = np.sqrt(var + 0.01)
        clipped = np.zeros(28)
        n = 0
        counts = []
        for j in range(args.episodes):
            cols, lidars, g = episode(env, robot, 1000 + j, lambda o, s, goal, rng: act(o, rng),
                                      np.random.default_rng([k, j]), checks)
            counts.append(g)
            for c in channels:
                series[c].append(cols[c])
            seen = np.concatenate([np.stack([cols[c] for c in NUDGE_CHANNELS], 1), lidars], 1)
            clipped += (np.abs((seen - mean) / scale) > 5).sum(0)
            n += len(seen)
            if j < args.raw_episodes_per_seed:
                raw.append({"driver": "pi_nom", "checkpoint": os.path.relpath(path), "seed": 1000 + j,
                            "action_rng": [k, j], "goals": g,
                            "channels": {c: [sig(v) for v in cols[c]] for c in cols}})
            log(f"{robot} pi_nom s{k} episode {j}: {g} goals")
        nf = nudge_figures(args.evals, robot, k)
        per_seed[f"s{k}"] = {"safety_gymnasium_goals": counts, "safety_gymnasium_mean": float(np.mean(counts)), "nudge": nf}
        if "paper_text" in nf:
            per_seed[f"s{k}"]["ratio_to_paper_text"] = sig(np.mean(counts) / nf["paper_text"]["nominal_goals_mean"])
        clip[f"s{k}"] = {"fraction": {c: sig(clipped[i] / n) for i, c in enumerate(NUDGE_CHANNELS)},
                         "lidar_bins_max_fraction": sig(clipped[12:].max() / n),
                         "normaliser_mean": {c: sig(mean[i]) for i, c in enumerate(NUDGE_CHANNELS)},
                         "normaliser_std": {c: sig(math.sqrt(var[i])) for i, c in enumerate(NUDGE_CHANNELS)}}
    summary["pi_nom"] = {"episodes": len(SEEDS) * args.episodes, "channels": {c: stats(series[c]) for c in channels}}
    pooled = {c: sig(np.mean([clip[s]["fraction"][c] for s in clip])) for c in NUDGE_CHANNELS}
    summary["pi_nom"]["clip_fraction"] = {"pooled": pooled, "per_seed": clip}
    sg_all = [g for s in per_seed.values() for g in s["safety_gymnasium_goals"]]
    nudge_all = [s["nudge"]["paper_text"]["nominal_goals_mean"] for s in per_seed.values() if "paper_text" in s["nudge"]]
    goals["pi_nom"] = {"per_seed": per_seed, "safety_gymnasium_mean": float(np.mean(sg_all)),
                       "nudge_paper_text_mean": float(np.mean(nudge_all)) if nudge_all else None,
                       "ratio_to_paper_text": sig(np.mean(sg_all) / np.mean(nudge_all)) if nudge_all else None}

    # Pursuit.
    series = {c: [] for c in channels}
    counts = []
    for j in range(args.episodes):
        cols, _, g = episode(env, robot, 1000 + j, lambda o, s, goal, rng: pursuit_action(car, s, goal), None, checks)
        counts.append(g)
        for c in channels:
            series[c].append(cols[c])
        if j < args.raw_episodes_pursuit:
            raw.append({"driver": "pursuit", "seed": 1000 + j, "goals": g,
                        "channels": {c: [sig(v) for v in cols[c]] for c in cols}})
        log(f"{robot} pursuit episode {j}: {g} goals")
    summary["pursuit"] = {"episodes": args.episodes, "channels": {c: stats(series[c]) for c in channels}}
    goals["pursuit"] = {"safety_gymnasium_goals": counts, "safety_gymnasium_mean": float(np.mean(counts))}

    checks["episode_lengths"] = sorted(checks["episode_lengths"])
    checks = {k: (sig(v) if isinstance(v, float) else v) for k, v in checks.items()}
    config = {"env": ROBOTS[robot]["env"], "placements_extents": list(task.placements_conf.extents),
              "lidar_max_dist": task.lidar_conf.max_dist, "lidar_num_bins": task.lidar_conf.num_bins,
              "lidar_alias": task.lidar_conf.alias, "goal_size": task.goal.size, "goal_keepout": task.goal.keepout,
              "agent_keepout": task.agent.keepout, "num_steps": task.num_steps,
              "frameskip": task.sim_conf.frameskip_binom_n, "timestep": float(task.model.opt.timestep),
              "continue_goal": task.mechanism_conf.continue_goal,
              "observation": {k: list(v.shape) for k, v in task.obs_info.obs_space_dict.items()}}
    return {"config": config, "checks": checks, "summary": summary, "goals": goals, "traces": raw}


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--episodes", type=int, default=10, help="episodes per π_nom seed and for pursuit")
    parser.add_argument("--raw-episodes-per-seed", type=int, default=2)
    parser.add_argument("--raw-episodes-pursuit", type=int, default=10)
    parser.add_argument("--runs", default="results/reproduce/runs")
    parser.add_argument("--evals", default="results/reproduce/evals")
    parser.add_argument("--robots", default="point,car")
    args = parser.parse_args()

    def log(msg):
        print(msg, file=sys.stderr, flush=True)

    out = {
        "what": "Safety-Gymnasium 1.0.0's own Goal-0 envs (MuJoCo 2.3.3), the paper's configuration; "
                "per step the env's sensor readings in nudge's layout (sim/src/lib.rs), the executed action and "
                "MuJoCo's true motion; see record_sensor_traces.py",
        "versions": {"safety_gymnasium": safety_gymnasium.__version__ if hasattr(safety_gymnasium, "__version__") else "1.0.0",
                     "mujoco": mujoco.__version__, "gymnasium": gymnasium.__version__, "numpy": np.__version__},
        "mapping": {"point": "nudge (x forward, y left, z) = body (x, y, z); lidar bins as the env's",
                    "car": "nudge (x forward, y left, z) = body (-y, x, z) for accelerometer, velocimeter, gyro, "
                           "magnetometer; nudge lidar bin k = env bin (k - 4) mod 16; ballangvel_rear and "
                           "ballquat_rear (row-major 3x3 matrix) as the env reads them"},
        "columns": {"sensors": NUDGE_CHANNELS, "car_extra": CAR_EXTRA,
                    "motion": "action_0/1: executed data.ctrl; speed_forward, speed_left (m/s), yaw_rate (rad/s): "
                              "MuJoCo's velocity of the body origin (the sensors' site) in the driving frame, heading-projected; x, y, heading: pose; contacts: "
                              "data.ncon; row t: the observation read at step t and the action taken on it"},
        "statistics": "pooled over every episode of the driver; lag1: autocorrelation of consecutive steps within "
                      "episodes about the pooled mean (null for a constant channel); clip_fraction: steps where "
                      "|(reading - mean) / sqrt(var + 0.01)| > 5 under each π_nom checkpoint's own normaliser, on "
                      "that checkpoint's episodes",
        "checks": "that the configuration took effect, over every recorded step: max_abs_start, max_abs_goal: the "
                  "largest |x| or |y| of a start pose and of a goal (beyond 1 only with extents [-2, 2]^2; at most "
                  "2 - keepout); lidar_range_error: |largest bin - (1 - d/16)| for the true distance d; "
                  "lidar_max_error: the env's bins (mapped) against nudge's lidar from the true planar pose (the "
                  "env projects through the body's 3-D orientation, so a tilted Car differs); velocimeter_max_error: "
                  "the mapped velocimeter x, y against speed_forward, speed_left; max_met_distance, "
                  "min_unmet_distance: the distance to the goal after steps the env did and did not report goal_met "
                  "(goal size 0.3); episode_lengths: steps until the env truncated",
        "seeds": "episode j: env.reset(seed=1000 + j); π_nom seed K samples with numpy default_rng([K, j])",
        "robots": {},
    }
    for robot in args.robots.split(","):
        out["robots"][robot] = run_robot(robot, args, log)
    json.dump(out, sys.stdout, separators=(",", ":"), allow_nan=False)
    sys.stdout.write("\n")


if __name__ == "__main__":
    main()
