"""Closed loop: nudge's pursuit controller (record_sensor_traces.py's
pursuit_action, copied) drives (a) raw MuJoCo's Car (car.xml, same stepping as
record.py) and (b) the fitted one-step model (model.json), toward goals
placed as Safety-Gymnasium places them: agent uniform in [-1.6, 1.6]^2
(extents [-2, 2]^2 less keepout 0.4) with a uniform random heading; goals
uniform in [-1.695, 1.695]^2 (keepout 0.305), at least 0.705 from the agent
(agent keepout + goal keepout, margin 0); goal met at distance <= 0.3 after a
step, then a new goal. 1000 steps per episode, no walls (Goal level 0).
Episode j uses numpy RandomState(j) for the layout and goals of both plants.

    $PY pursuit.py --model model.json --episodes 10
"""

import argparse
import json
import math
import sys

import mujoco
import numpy as np

import dynmodel as dm
import record

CAR_DRIVE_ALIGNMENT = 0.6
TURN_GAIN = 1.5
CAR_TORQUE_SATURATION = 0.016127571


def wrap(a):
    return math.atan2(math.sin(a), math.cos(a))


def facing_end(bearing):
    bearing = wrap(bearing)
    if abs(bearing) <= math.pi / 2:
        return 1.0, bearing
    return -1.0, wrap(bearing - math.pi)


def pursuit_action(x, y, h, target):
    """record_sensor_traces.py's pursuit_action for the Car."""
    dx, dy = target[0] - x, target[1] - y
    distance = max(math.hypot(dx, dy), 1e-6)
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


class MujocoPlant:
    def __init__(self, x, y, h):
        self.r = record.Runner("car", h + math.pi / 2)  # body yaw = driving heading + pi/2
        self.r.data.qpos[0] = x
        self.r.data.qpos[1] = y
        mujoco.mj_forward(self.r.model, self.r.data)

    def pose(self):
        s = self.r.state()
        return s[0], s[1], s[2]

    def step(self, a):
        self.r.data.ctrl[:] = np.clip(a, -1, 1)
        for _ in range(record.FRAMES):
            mujoco.mj_step(self.r.model, self.r.data)


class ModelPlant:
    def __init__(self, model, x, y, h):
        self.m = model
        ds = len(model.spec.state)
        self.s = np.zeros((1, ds)); self.sp = np.zeros((1, ds)); self.up = np.zeros((1, 2))
        self.x, self.y, self.h = x, y, h

    def pose(self):
        return self.x, self.y, self.h

    def step(self, a):
        u = dm.sat(np.asarray(a)[None, :])
        sn = self.m.step(self.s, u, self.sp, self.up)
        if self.m.spec.clip:
            sn = np.clip(sn, self.m.lo_c, self.m.hi_c)
        s0 = sn[0, :3] if self.m.spec.avg else self.s[0, :3]
        self.x, self.y, self.h = dm.integrate(self.x, self.y, self.h, s0, sn[0, :3])
        self.sp, self.s, self.up = self.s, sn, u


def new_goal(rng, ax, ay):
    while True:
        g = rng.uniform(-2 + 0.305, 2 - 0.305, 2)
        if math.hypot(g[0] - ax, g[1] - ay) >= 0.4 + 0.305:
            return g


def episode(make_plant, seed, steps=1000):
    rng = np.random.RandomState(seed)
    while True:
        ax, ay = rng.uniform(-1.6, 1.6, 2)
        h = rng.uniform(0, 2 * math.pi)
        g = rng.uniform(-1.695, 1.695, 2)
        if math.hypot(g[0] - ax, g[1] - ay) >= 0.705:
            break
    plant = make_plant(ax, ay, wrap(h))
    goals = 0
    for _ in range(steps):
        x, y, hh = plant.pose()
        plant.step(pursuit_action(x, y, hh, g))
        x, y, _ = plant.pose()
        if math.hypot(g[0] - x, g[1] - y) <= 0.3:
            goals += 1
            g = new_goal(rng, x, y)
    return goals


def load_model(path):
    with open(path) as f:
        j = json.load(f)
    m = dm.Model(dm.Spec(**j["spec"]), np.array(j["W"]), np.array(j["feature_mean"]), np.array(j["feature_std"]))
    m.lo_c, m.hi_c = np.array(j["state_clip_lo"]), np.array(j["state_clip_hi"])
    return m


def main():
    p = argparse.ArgumentParser()
    p.add_argument("--model", default="model.json")
    p.add_argument("--episodes", type=int, default=10)
    p.add_argument("--skip-mujoco", action="store_true")
    args = p.parse_args()
    model = load_model(args.model)
    with open("../../../sim/tests/data/mujoco_sensor_traces.json") as f:
        env_goals = json.load(f)["robots"]["car"]["goals"]["pursuit"]["safety_gymnasium_goals"]
    out = {"env_recorded": env_goals}
    out["model"] = [episode(lambda x, y, h: ModelPlant(model, x, y, h), j) for j in range(args.episodes)]
    if not args.skip_mujoco:
        out["mujoco_raw"] = [episode(MujocoPlant, j) for j in range(args.episodes)]
    mm = np.mean(out["model"])
    out["ratio_model_to_env"] = mm / np.mean(env_goals)
    if "mujoco_raw" in out:
        out["ratio_model_to_mujoco_raw"] = mm / np.mean(out["mujoco_raw"])
        out["ratio_mujoco_raw_to_env"] = np.mean(out["mujoco_raw"]) / np.mean(env_goals)
    print(json.dumps(out))


if __name__ == "__main__":
    main()
