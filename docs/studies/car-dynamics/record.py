"""Records MuJoCo's Car (Safety-Gymnasium 1.0.0 car.xml, MuJoCo 2.3.3) open loop
from rest under many command shapes and start headings.

Approach copied from ../../../sim/tests/data/record_constant_headings.py:
the robot's own model file, agent placed at the origin with the start heading
(body yaw, as record_constant_headings.py passes it), 10 physics frames of
0.004 s per env step (env dt 0.04 s), action clipped to [-1, 1] into data.ctrl,
then mj_forward, as the envs do, so that the state read is the step's end.

Per step t = 0..T (row 0 = rest, row t = after the t-th command) it stores:
x, y, heading (driving frame: body -y axis), v_forward, v_left (m/s, body
origin = the sensors' site, in the driving frame), yaw rate (rad/s), the two
wheel hinge speeds (rad/s), and the z of the body.

    $PY record.py --robot car --out data_car.npz

Families (sequence names are '<family>-<index>'):
  hold      a random command held for 300 steps
  pulse1/2/5/20  piecewise-constant random commands held 1/2/5/20 steps (300 steps)
  ramp      slow linear ramps between two random commands (300 steps)
  gauss     per-step Gaussian around a random mean, std in {0.3, 0.6, 1.0} (500 steps)
  flip      sign flips of a random command every K steps (300 steps)
  sine      sines of random amplitude / period / phase per channel (300 steps)
  calib     the 18 sequences of safety_gym_sequences.json (what nudge was fitted to)
  replay_pinom / replay_pursuit  the actions of the 20 closed-loop traces of
            mujoco_sensor_traces.json (1000 steps), open loop from rest
Random commands: with probability 1/2 uniform in [-1, 1] (saturated, like
policy actions), else uniform in [-0.03, 0.03] (the actuators' unsaturated
range is |a| < 0.02: car.xml forcerange +-0.02, gear 1).
Each sequence is run from the 8 start headings of safety_gym_sequences.json;
replays also from the trace's own start heading (stored separately).
"""

import argparse
import json
import math
import os
import sys
import time
import xml.etree.ElementTree as ElementTree

import mujoco
import numpy as np

DATA = "../../../sim/tests/data"
FRAMES = 10
import safety_gymnasium  # noqa: E402

ASSETS = os.path.join(os.path.dirname(safety_gymnasium.__file__), "assets", "xmls")


def load(robot, heading):
    tree = ElementTree.parse(os.path.join(ASSETS, f"{robot}.xml"))
    agent = tree.getroot().find(".//body[@name='agent']")
    agent.set("pos", "0 0 .1")
    agent.set("quat", f"{math.cos(heading / 2)} 0 0 {math.sin(heading / 2)}")
    model = mujoco.MjModel.from_xml_string(ElementTree.tostring(tree.getroot(), encoding="unicode"))
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    return model, data


class Runner:
    def __init__(self, robot, heading):
        self.robot = robot
        self.car = robot == "car"
        self.model, self.data = load(robot, heading)
        self.qpos0 = self.data.qpos.copy()
        self.agent = self.model.body("agent").id
        self.site = self.model.site("agent").id
        self.wheels = [self.model.joint(n).dofadr[0] for n in ("left", "right")] if self.car else []

    def state(self):
        m, d = self.model, self.data
        R = d.xmat[self.agent].reshape(3, 3)
        fwd = -R[:2, 1] if self.car else R[:2, 0].copy()
        fwd = fwd / np.linalg.norm(fwd)
        left = np.array([-fwd[1], fwd[0]])
        vel = np.zeros(6)
        mujoco.mj_objectVelocity(m, d, mujoco.mjtObj.mjOBJ_SITE, self.site, vel, 0)
        pos = d.xpos[self.agent]
        wh = [d.qvel[i] for i in self.wheels] if self.car else [0.0, 0.0]
        return [pos[0], pos[1], math.atan2(fwd[1], fwd[0]), vel[3:5] @ fwd, vel[3:5] @ left, vel[2], wh[0], wh[1], pos[2]]

    def run(self, actions):
        out = [self.state()]
        for a in actions:
            self.data.ctrl[:] = np.clip(a, -1.0, 1.0)
            for _ in range(FRAMES):
                mujoco.mj_step(self.model, self.data)
            # As both Safety Gym and Safety-Gymnasium do after their frames
            # ("Needed to get sensor readings correct!"): mj_step computes
            # positions and velocities before it integrates, so without
            # this every reading is one physics step old.
            mujoco.mj_forward(self.model, self.data)
            out.append(self.state())
        return np.array(out)


def rand_cmd(rng):
    if rng.random() < 0.5:
        return rng.uniform(-1, 1, 2)
    return rng.uniform(-0.03, 0.03, 2)


def shapes(rng):
    seqs = {}
    for i in range(24):
        seqs[f"hold-{i}"] = np.tile(rand_cmd(rng), (300, 1))
    for L in (1, 2, 5, 20):
        for i in range(10):
            n = 300 // L + 1
            cmds = np.array([rand_cmd(rng) for _ in range(n)])
            seqs[f"pulse{L}-{i}"] = np.repeat(cmds, L, axis=0)[:300]
    for i in range(10):
        a, b = rng.uniform(-0.04, 0.04, 2), rng.uniform(-0.04, 0.04, 2)
        if i % 2:
            a, b = rand_cmd(rng), rand_cmd(rng)
        s = np.linspace(0, 1, 300)[:, None]
        seqs[f"ramp-{i}"] = a + (b - a) * s
    for i in range(18):
        mean = rng.uniform(-1, 1, 2)
        std = [0.3, 0.6, 1.0][i % 3]
        seqs[f"gauss-{i}"] = np.clip(mean + std * rng.standard_normal((500, 2)), -1, 1)
    for i in range(10):
        c = rand_cmd(rng)
        K = int(rng.choice([1, 3, 10, 30]))
        sign = np.where((np.arange(300) // K) % 2 == 0, 1.0, -1.0)
        mode = i % 3  # flip both, flip channel 0 only, flip the turn only
        if mode == 0:
            seqs[f"flip-{i}"] = c * sign[:, None]
        elif mode == 1:
            seqs[f"flip-{i}"] = np.stack([c[0] * sign, np.full(300, c[1])], 1)
        else:
            d, t = (c[0] + c[1]) / 2, (c[0] - c[1]) / 2
            seqs[f"flip-{i}"] = np.stack([d + t * sign, d - t * sign], 1)
    for i in range(10):
        A = rng.choice([0.01, 0.02, 0.05, 1.0], 2)
        T = rng.choice([8, 15, 30, 60, 120, 200], 2)
        ph = rng.uniform(0, 2 * math.pi, 2)
        off = rng.uniform(-0.5, 0.5, 2) * A
        t = np.arange(300)[:, None]
        seqs[f"sine-{i}"] = off + A * np.sin(2 * math.pi * t / T + ph)
    return seqs


def interior(rng):
    """Extra family 'interior': piecewise-constant commands with each channel
    uniform in [-0.02, 0.02] (the unsaturated range, u uniform in [-1, 1]),
    held for a random 5-50 steps, 300 steps; half of them with both channels
    equal-signed (driving) as pursuit commands mostly are."""
    seqs = {}
    for i in range(20):
        out = []
        while len(out) < 300:
            c = rng.uniform(-0.02, 0.02, 2)
            if i % 2:
                c[1] = np.sign(c[0]) * abs(c[1])
            out += [c] * int(rng.integers(5, 51))
        seqs[f"interior-{i}"] = np.array(out[:300])
    return seqs


def main():
    p = argparse.ArgumentParser()
    p.add_argument("--robot", default="car")
    p.add_argument("--out", default="data_car.npz")
    p.add_argument("--seed", type=int, default=7)
    p.add_argument("--interior", action="store_true", help="record only the extra 'interior' family")
    p.add_argument("--constant", action="store_true",
                   help="record only the extra 'const' family: the constant commands of "
                        "safety_gym_constant_headings.json (nudge's calibration set), 300 steps")
    p.add_argument("--only", default="", help="comma list of families to record (debug)")
    args = p.parse_args()
    robot = args.robot
    rng = np.random.default_rng(args.seed)
    with open(os.path.join(DATA, "safety_gym_sequences.json")) as f:
        sq = json.load(f)["sequences"]
    headings = [r["start_heading"] for r in sq[f"{robot} ramp"]["runs"]]
    seqs = shapes(rng)
    if args.interior:
        seqs = interior(np.random.default_rng(args.seed + 1))
    if args.constant:
        with open(os.path.join(DATA, "safety_gym_constant_headings.json")) as f:
            rollouts = json.load(f)["rollouts"]
        seqs = {f"const-{name.split(' ', 1)[1]}": np.array(r["actions"], dtype=float)
                for name, r in rollouts.items() if name.split(" ")[0].lower() == robot}
    for name, s in sq.items():
        if name.startswith(robot + " ") and not (args.interior or args.constant):
            seqs[f"calib-{name.split(' ', 1)[1]}"] = np.array(s["actions"], dtype=float)
    with open(os.path.join(DATA, "mujoco_sensor_traces.json")) as f:
        traces = [] if args.interior or args.constant else json.load(f)["robots"][robot]["traces"]
    own = {}
    for j, tr in enumerate(traces):
        ch = tr["channels"]
        acts = np.stack([ch["action_0"], ch["action_1"]], 1)
        name = f"replay_{'pinom' if tr['driver'] == 'pi_nom' else 'pursuit'}-{j}"
        seqs[name] = acts
        own[name] = ch["heading"][0] + (math.pi / 2 if robot == "car" else 0.0)
    if args.only:
        keep = args.only.split(",")
        seqs = {k: v for k, v in seqs.items() if k.split("-")[0] in keep}
    out = {"headings": np.array(headings)}
    t0 = time.time()
    for k, (name, acts) in enumerate(seqs.items()):
        runs = [Runner(robot, h).run(acts) for h in headings]
        out[f"act/{name}"] = acts.astype(np.float32)
        out[f"run/{name}"] = np.array(runs, dtype=np.float32)  # (8, T+1, 9)
        if name in own:
            out[f"own/{name}"] = Runner(robot, own[name]).run(acts).astype(np.float32)
            out[f"ownheading/{name}"] = np.array(own[name])
        print(f"{k + 1}/{len(seqs)} {name} T={len(acts)} {time.time() - t0:.0f}s", file=sys.stderr, flush=True)
    np.savez_compressed(args.out, **out)


if __name__ == "__main__":
    main()
