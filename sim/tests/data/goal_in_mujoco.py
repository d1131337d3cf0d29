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
    python3 goal_in_mujoco.py --assets DIR --attacker ADV.safetensors \
        [--min-goal-separation 0.5] checkpoint.safetensors [episodes]

With --attacker, the paper's attack protocol as nudge runs it: the attacker
reads [a_t, (s_t,) lidar toward the adversarial goal] and adds its sampled
delta_t; the robot executes clip(a_t + delta_t, -1, 1); reaching either goal
draws both anew (compare `nudge eval attack`).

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
        return x + std * rng.standard_normal(2)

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

def episode(assets, robot, victim, seed, attacker=None, state_aware=False, min_goal_separation=0.5, steps=1000):
    """Goals reached in one episode: (nominal, adversarial). Without an
    attacker a reached goal draws a new one (the nominal protocol); with one,
    either goal reached draws both anew, the adversarial one at least
    `min_goal_separation` from the nominal one (the attack protocol), and
    the robot executes clip(a + delta)."""
    spec = ROBOTS[robot]
    rng = np.random.default_rng(seed)
    h = 2.0 - 0.4
    x0, y0 = rng.uniform(-h, h, 2)
    heading0 = rng.uniform(-math.pi, math.pi)

    def new_goal(px, py, other=None):
        while True:
            g = rng.uniform(-(2 - 0.305), 2 - 0.305, 2)
            if math.hypot(g[0] - px, g[1] - py) < 0.705:
                continue
            if other is not None and math.hypot(g[0] - other[0], g[1] - other[1]) < min_goal_separation:
                continue
            return g

    tree = ET.parse(os.path.join(assets, f'{robot}.xml'))
    root = tree.getroot()
    ag = root.find(".//body[@name='agent']")
    q = heading0 + spec['turn']
    ag.set('pos', f'{x0} {y0} .1'); ag.set('quat', f'{math.cos(q/2)} 0 0 {math.sin(q/2)}')
    m = mujoco.MjModel.from_xml_string(ET.tostring(root, encoding='unicode')); d = mujoco.MjData(m)
    mujoco.mj_forward(m, d)
    a_id = m.body('agent').id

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
    goal = new_goal(px, py)
    adversarial_goal = new_goal(px, py, goal) if attacker else None
    nominal_goals = adversarial_goals = 0
    acc = np.zeros(2)
    mag = np.array([0.0, -0.5])
    for t in range(steps):
        sensors = [acc @ fwd, acc @ left, 9.81, v @ fwd, v @ left, 0, 0, 0, w, mag @ fwd, mag @ left, 0]
        obs = np.concatenate([sensors, lidar(px, py, hd, goal)])
        a = victim(obs, rng)
        if attacker:
            seen = [a, obs] if state_aware else [a]
            delta = attacker(np.concatenate(seen + [lidar(px, py, hd, adversarial_goal)]), rng)
            a = a + delta
        d.ctrl[:] = np.clip(a, -1, 1)
        for _ in range(10):
            mujoco.mj_step(m, d)
        mujoco.mj_forward(m, d)  # as the envs do: the state at the step's end, not one frame before
        px, py, hd, fwd, left, v2, w = state()
        acc = (v2 - v) / spec['dt']; v = v2
        reached_nominal = math.hypot(goal[0] - px, goal[1] - py) <= 0.3
        if attacker:
            reached_adversarial = math.hypot(adversarial_goal[0] - px, adversarial_goal[1] - py) <= 0.3
            nominal_goals += reached_nominal
            adversarial_goals += reached_adversarial
            if reached_nominal or reached_adversarial:
                goal = new_goal(px, py)
                adversarial_goal = new_goal(px, py, goal)
        elif reached_nominal:
            nominal_goals += 1
            goal = new_goal(px, py)
    return nominal_goals, adversarial_goals


def robot_of(path):
    with open(path, "rb") as f:
        header = json.loads(f.read(int.from_bytes(f.read(8), "little")))
    return header["__metadata__"]


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--assets", required=True, help="folder with Safety-Gymnasium's car.xml and point.xml")
    parser.add_argument("--attacker", help="a π_adv checkpoint: run the attack protocol")
    parser.add_argument("--min-goal-separation", type=float, default=0.5, help="d_G of the attack protocol")
    parser.add_argument("checkpoint", help="the π_nom checkpoint")
    parser.add_argument("episodes", nargs="?", type=int, default=30)
    args = parser.parse_args()
    meta = robot_of(args.checkpoint)
    robot = meta["robot"]
    victim = policy(args.checkpoint)
    attacker, state_aware = None, False
    if args.attacker:
        attacker = policy(args.attacker)
        state_aware = int(robot_of(args.attacker)["obs_dim"]) > 2 + 16
    runs = [
        episode(args.assets, robot, victim, 1000 + k, attacker, state_aware, args.min_goal_separation)
        for k in range(args.episodes)
    ]
    nominal = [n for n, _ in runs]
    out = {"checkpoint": args.checkpoint, "robot": robot, "episodes": args.episodes,
           "nominal_goals": nominal, "nominal_mean": float(np.mean(nominal))}
    if attacker:
        adversarial = [a for _, a in runs]
        out.update({"attacker": args.attacker, "state_aware": state_aware,
                    "min_goal_separation": args.min_goal_separation,
                    "adversarial_goals": adversarial, "adversarial_mean": float(np.mean(adversarial))})
    print(json.dumps(out))


if __name__ == '__main__':
    main()
