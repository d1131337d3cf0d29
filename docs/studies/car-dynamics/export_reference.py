"""Writes the recorded command shapes as a calibration reference for nudge's
tests: sim/tests/data/mujoco_{robot}_shapes.json, in the format of
safety_gym_sequences.json (actions, and per start heading the displacement
forward / left in the initial body frame and the accumulated yaw at the
checked steps), the sequences fit_eval.py's split holds out (40 % of each
family, but calib, the shared set nudge's calibration already holds); and the 20 closed-loop traces' replays (all held out) with MuJoCo's
path length and total |turn| from the trace's own start heading and from
the 8 start headings (other_headings: the calibration compares with their
median and allows half their spread, as it does the sequences).

    $PY export_reference.py --data /tmp/dyn-study/data_car.npz \
        --extra /tmp/dyn-study/data_car_interior.npz > ../../../sim/tests/data/mujoco_car_shapes.json
    $PY export_reference.py --robot point --data /tmp/pt/data_point.npz \
        --extra /tmp/pt/data_point_interior.npz > ../../../sim/tests/data/mujoco_point_shapes.json
"""

import argparse
import json
import sys

import numpy as np

import dynmodel as dm
import fit_eval as fe


def main():
    p = argparse.ArgumentParser()
    p.add_argument("--data", default="data_car.npz")
    p.add_argument("--extra", default="")
    p.add_argument("--robot", default="car", choices=["car", "point"])
    p.add_argument("--part", default="held", choices=["held", "fitted"],
                   help="held: the held-out sequences and the replays (the tests' file); fitted: the "
                        "fitted sequences, for a calibration fit (calibrate's CALIBRATE_SHAPES)")
    args = p.parse_args()
    seqs = fe.load(args.data, [e for e in args.extra.split(",") if e])
    sequences, replays = {}, {}
    for name, s in seqs.items():
        acts = [[round(float(a), 6) for a in row] for row in s["acts"]]
        if s["own"] is not None and args.part == "fitted":
            continue
        if s["own"] is not None:
            path, turn = dm.path_turn(s["own"])
            others = [dm.path_turn(r) for r in s["runs"]]
            replays[f"{args.robot} {name}"] = {"actions": acts, "path_length_m": round(path, 5),
                                               "total_abs_turn_rad": round(turn, 5),
                                               "other_headings": [{"path_length_m": round(p, 5),
                                                                   "total_abs_turn_rad": round(t, 5)}
                                                                  for p, t in others]}
            continue
        steps = [t for t in fe.CHECK if t < len(s["runs"][0])]
        runs = []
        for r in s["runs"]:
            d = dm.disp(r)
            runs.append({"rows": [{"step": t, "forward": round(float(d[t, 0]), 5), "left": round(float(d[t, 1]), 5),
                                   "yaw": round(float(d[t, 2]), 5)} for t in steps]})
        # calib: the shared sequences, already nudge's calibration set
        if s["held"] == (args.part == "held") and s["fam"] != "calib":
            sequences[f"{args.robot} {name}"] = {"actions": acts, "runs": runs}
    what = ("the sequences fit_eval.py holds out; replays: the closed-loop traces' actions, "
            "MuJoCo's own path and turn from the trace's start heading and from the 8 others"
            if args.part == "held"
            else "the sequences fit_eval.py fits (no replays)")
    json.dump({"source": f"MuJoCo 2.3.3 with Safety-Gymnasium 1.0.0's {args.robot}.xml, recorded by "
                         "docs/studies/car-dynamics/record.py (8 start headings per sequence); " + what,
               "sequences": sequences, "replays": replays}, sys.stdout, separators=(",", ":"))
    print()


if __name__ == "__main__":
    main()
