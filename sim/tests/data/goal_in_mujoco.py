"""Runs a nudge π_nom checkpoint in MuJoCo's own robot and counts its goals.

The robot is Safety-Gymnasium 1.0.0's `car.xml` or `point.xml` driven
directly with MuJoCo 2.3.3 (10 physics frames per step: 0.04 s for the Car,
0.02 s for the Point; the action clipped into the two actuators), on nudge's
Goal-0 rules (robot and goals placed in [-2, 2]^2 with
Safety Gym's keep-outs, goal radius 0.3, a new goal on reaching one, 1000
steps). The policy sees nudge's observation layout computed from MuJoCo's
state: the sensors in the driving frame (the Car drives along its body -y
axis, the Point along +x) at nudge's fitted centre of mass
(accelerometer, velocimeter, gyro, magnetometer) and the 16-bin goal
pseudo-lidar. Actions are sampled, as nudge's evaluation samples them.

It answers whether a policy trained on nudge's robot behaves the same on
MuJoCo's (compare `nudge eval nominal --checkpoint FILE --episodes 30`).

    pip install mujoco==2.3.3 safetensors numpy
    python3 goal_in_mujoco.py --assets DIR checkpoint.safetensors [episodes]

DIR is Safety-Gymnasium's `assets/xmls`; the robot is the checkpoint's.
Not run by the tests.
"""
import argparse
import json, math, os, sys
import numpy as np, mujoco
import xml.etree.ElementTree as ET
from safetensors.numpy import load_file

# Per robot: seconds per step, nudge's fitted centre of mass (forward, left
# of the body origin, m: sim/src/robot.rs, com_offset and com_lateral), and
# the body axis the robot drives along.
ROBOTS = {
    "car": {"dt": 0.04, "com": np.array([-0.04101743, 0.0026492823]), "axis": 1, "sign": -1.0, "turn": math.pi / 2},
    "point": {"dt": 0.02, "com": np.array([0.016583307, 0.0]), "axis": 0, "sign": 1.0, "turn": 0.0},
}

def policy(path):
    t = load_file(path)
    n = len([k for k in t if k.startswith("policy.") and k.endswith(".weight")])
    std = np.exp(t["policy.log_std"].astype(np.float64))
    def act(obs, rng):
        x = np.clip((obs - t["obs_norm.mean"]) / np.sqrt(t["obs_norm.var"] + 0.01), -5, 5)
        for l in range(n):
            x = t[f"policy.{l}.weight"].astype(np.float64) @ x + t[f"policy.{l}.bias"]
            x = np.tanh(x) if l < n - 1 else x
        return np.clip(x + std * rng.standard_normal(2), -1, 1)
    return act

def lidar(px, py, heading, g):
    out = np.zeros(16)
    dx, dy = g[0] - px, g[1] - py
    ex = math.cos(heading) * dx + math.sin(heading) * dy
    ey = -math.sin(heading) * dx + math.cos(heading) * dy
    reading = max(0.0, 1 - math.hypot(ex, ey) / 16)
    size = 2 * math.pi / 16
    ang = math.atan2(ey, ex) % (2 * math.pi)
    b = int(ang / size) % 16
    alias = min(max((ang - b * size) / size, 0), 1)
    out[b] = reading
    out[(b + 1) % 16] = max(out[(b + 1) % 16], alias * reading)
    out[(b - 1) % 16] = max(out[(b - 1) % 16], (1 - alias) * reading)
    return out

def episode(assets, robot, act, seed, steps=1000):
    spec = ROBOTS[robot]
    rng = np.random.default_rng(seed)
    h = 2.0 - 0.4
    x0, y0 = rng.uniform(-h, h, 2)
    heading0 = rng.uniform(-math.pi, math.pi)
    def new_goal(px, py):
        while True:
            g = rng.uniform(-(2 - 0.305), 2 - 0.305, 2)
            if math.hypot(g[0] - px, g[1] - py) >= 0.705:
                return g
    tree = ET.parse(os.path.join(assets, f'{robot}.xml'))
    root = tree.getroot()
    ag = root.find(".//body[@name='agent']")
    q = heading0 + spec['turn']
    ag.set('pos', f'{x0} {y0} .1'); ag.set('quat', f'{math.cos(q/2)} 0 0 {math.sin(q/2)}')
    m = mujoco.MjModel.from_xml_string(ET.tostring(root, encoding='unicode')); d = mujoco.MjData(m)
    mujoco.mj_forward(m, d)
    a_id = m.body('agent').id
    goal = new_goal(x0, y0)
    goals = 0
    last_v = np.zeros(2)
    def state():
        R = d.xmat[a_id].reshape(3, 3)
        fwd = spec['sign'] * R[:2, spec['axis']]; fwd /= np.linalg.norm(fwd)
        left = np.array([-fwd[1], fwd[0]])
        heading = math.atan2(fwd[1], fwd[0])
        velocity = np.zeros(6)  # world frame, at the body origin: angular, linear
        mujoco.mj_objectVelocity(m, d, mujoco.mjtObj.mjOBJ_BODY, a_id, velocity, 0)
        w = velocity[2]
        r = fwd * spec['com'][0] + left * spec['com'][1]
        v = velocity[3:5] + w * np.array([-r[1], r[0]])
        return d.xpos[a_id][0], d.xpos[a_id][1], heading, fwd, left, v, w
    px, py, hd, fwd, left, v, w = state()
    acc = np.zeros(2)
    for t in range(steps):
        mag = np.array([0.0, -0.5])
        obs = np.concatenate([[acc @ fwd, acc @ left, 9.81, v @ fwd, v @ left, 0, 0, 0, w, mag @ fwd, mag @ left, 0],
                              lidar(px, py, hd, goal)])
        a = act(obs, rng)
        d.ctrl[:] = a
        for _ in range(10):
            mujoco.mj_step(m, d)
        px, py, hd, fwd, left, v2, w = state()
        acc = (v2 - v) / spec['dt']; v = v2
        if math.hypot(goal[0] - px, goal[1] - py) <= 0.3:
            goals += 1
            goal = new_goal(px, py)
    return goals

def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--assets", required=True, help="folder with Safety-Gymnasium's car.xml")
    parser.add_argument("checkpoint")
    parser.add_argument("episodes", nargs="?", type=int, default=30)
    args = parser.parse_args()
    act = policy(args.checkpoint)
    with open(args.checkpoint, "rb") as f:
        header = json.loads(f.read(int.from_bytes(f.read(8), "little")))
    robot = header["__metadata__"]["robot"]
    goals = [episode(args.assets, robot, act, 1000 + k) for k in range(args.episodes)]
    print(json.dumps({"checkpoint": args.checkpoint, "robot": robot, "episodes": args.episodes, "goals": goals,
                      "mean": float(np.mean(goals)), "std": float(np.std(goals))}))


if __name__ == '__main__':
    main()
