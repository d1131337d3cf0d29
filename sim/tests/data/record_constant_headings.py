"""Records Safety Gym's robots under constant commands from 8 start headings.

safety_gym_open_loop.json holds each constant command from one start heading
(reset(seed=1), 0.92 rad). The Car's response in MuJoCo depends on its
heading (the pyramidal friction cone), so one heading is not what a model
that is the same from every heading can match: from the other seven
headings MuJoCo itself lies up to 6.5 times the tolerance away from it. This
script records the same commands from the 8 start headings of
safety_gym_sequences.json (reset(seed=k), k = 1..8), the way the sequences
were recorded, so that the calibration compares them with the median over
headings.

It drives MuJoCo directly with the robot's own model file (Safety-Gymnasium
1.0.0's `assets/xmls/car.xml` and `point.xml`; pass their folder), placed at
the origin with the start heading, 10 physics frames per env step, the
action clipped to [-1, 1] into the two actuators, then mj_forward as
Safety Gym calls it (without it the pose read is one physics frame old: at
most 0.007 m or rad apart over these rollouts). It first checks that its
heading-1 rollouts agree with safety_gym_open_loop.json (to 1 % or 0.015 m or rad; measured: at most 0.011, on the Point), so
that what it records is what Safety Gym recorded.

    pip install mujoco==2.3.3
    python3 record_constant_headings.py --assets DIR [--data DIR] > safety_gym_constant_headings.json

Not run by the tests (they read its output, committed beside it).
"""

import argparse
import json
import math
import os
import sys
import xml.etree.ElementTree as ElementTree

import mujoco
import numpy as np

STEPS = [1, 2, 5, 10, 20, 50, 100, 150, 200, 300]
FRAMES_PER_STEP = 10


def load(assets, robot, heading):
    tree = ElementTree.parse(os.path.join(assets, f"{robot}.xml"))
    agent = tree.getroot().find(".//body[@name='agent']")
    agent.set("pos", "0 0 .1")
    agent.set("quat", f"{math.cos(heading / 2)} 0 0 {math.sin(heading / 2)}")
    model = mujoco.MjModel.from_xml_string(ElementTree.tostring(tree.getroot(), encoding="unicode"))
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    return model, data


def body_heading(model, data):
    rotation = data.xmat[model.body("agent").id].reshape(3, 3)
    return math.atan2(rotation[1, 0], rotation[0, 0])


def rollout(assets, robot, heading, action, steps=300):
    """Rows at STEPS: displacement of the body origin in the initial frame
    of the robot's driving direction (the Car drives along its body -y
    axis, the Point along +x) and the accumulated yaw."""
    model, data = load(assets, robot, heading)
    agent = model.body("agent").id
    start = data.xpos[agent][:2].copy()
    initial = body_heading(model, data)
    base = initial - math.pi / 2 if robot == "car" else initial
    forward = np.array([math.cos(base), math.sin(base)])
    left = np.array([-math.sin(base), math.cos(base)])
    rows, yaw, last = [], 0.0, initial
    for step in range(1, steps + 1):
        data.ctrl[:] = np.clip(action, -1.0, 1.0)
        for _ in range(FRAMES_PER_STEP):
            mujoco.mj_step(model, data)
        # As Safety Gym does after its frames: mj_step computes positions
        # before it integrates, so without this the pose is one frame old.
        mujoco.mj_forward(model, data)
        now = body_heading(model, data)
        turn = now - last
        yaw += math.atan2(math.sin(turn), math.cos(turn))
        last = now
        if step in STEPS:
            moved = data.xpos[agent][:2] - start
            rows.append(
                {"step": step, "forward": float(moved @ forward), "left": float(moved @ left), "yaw": yaw}
            )
    return rows


def main():
    here = os.path.dirname(os.path.abspath(__file__))
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--assets", required=True, help="folder with car.xml and point.xml")
    parser.add_argument("--data", default=here, help="folder with the reference files")
    args = parser.parse_args()
    with open(os.path.join(args.data, "safety_gym_open_loop.json")) as f:
        constant = json.load(f)["rollouts"]
    with open(os.path.join(args.data, "safety_gym_sequences.json")) as f:
        sequences = json.load(f)["sequences"]

    out = {}
    for name, reference in constant.items():
        robot = name.split()[0].lower()
        action = json.loads(name.split(" ", 1)[1])
        starts = [(run["reset_seed"], run["start_heading"]) for run in sequences[f"{robot} ramp"]["runs"]]
        runs = [
            {"reset_seed": seed, "start_heading": heading, "rows": rollout(args.assets, robot, heading, action)}
            for seed, heading in starts
        ]
        first = {row["step"]: row for row in runs[0]["rows"]}
        for row in reference:
            for quantity in ("forward", "left", "yaw"):
                got, want = first[row["step"]][quantity], row[quantity]
                if abs(got - want) > max(0.015, 0.01 * abs(want)):
                    sys.exit(f"{name} {quantity} at step {row['step']}: {got:.4f} here, {want:.4f} in Safety Gym")
        out[name] = {"actions": [action] * 300, "runs": runs}
        print(f"{name}: recorded from {len(runs)} headings", file=sys.stderr)
    json.dump(
        {
            "source": "MuJoCo 2.3.3 with Safety-Gymnasium 1.0.0's car.xml and point.xml, by "
            "record_constant_headings.py; each command held for 300 steps from the 8 start headings "
            "of safety_gym_sequences.json; forward/left: displacement of the body origin in the "
            "initial body frame; yaw: accumulated yaw",
            "rollouts": out,
        },
        sys.stdout,
    )


if __name__ == "__main__":
    main()
