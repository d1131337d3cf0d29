"""Fits a one-step model (dynmodel.Spec given as JSON) on the fitted split of
data_car.npz and evaluates it open loop on both splits.

    $PY fit_eval.py --spec '{"degree": 2}' --name d2 [--save model.json]

Split (by sequence): replays (the 20 closed-loop traces' actions) are all
held out; in every other family sequence i (in recording order) is held out
when i % 5 in (1, 3) (40 %), fitted otherwise. Fitting uses every step of
every start heading of the fitted sequences.

Measures (as sim/src/calibration.rs): displacement forward / left in the
initial frame and accumulated yaw at CHECK steps against the median over the
8 headings, ratio = |model - median| / max(0.2 |median|, 0.05, half spread);
replays: path length and total |turn| (per-step pose), ratio = |model / ref -
1| / 0.1, ref = MuJoCo's open-loop replay of the same actions from rest from
the trace's own start heading ('own') and the median over the 8 headings.
"""

import argparse
import json
import sys
from collections import defaultdict

import numpy as np

import dynmodel as dm

CHECK = [10, 50, 100, 150, 300, 500]


def load(path="data_car.npz", extra=(), fit_all=()):
    """fit_all: families fitted whole (none of their sequences held out)."""
    seqs = {}
    for p in [path, *extra]:
        seqs.update(_load(p, fit_all))
    return seqs


def _load(path, fit_all=()):
    D = np.load(path)
    seqs = {}
    fam_count = defaultdict(int)
    for k in D.files:
        if not k.startswith("act/"):
            continue
        name = k[4:]
        fam = name.split("-")[0]
        i = fam_count[fam]; fam_count[fam] += 1
        held = fam.startswith("replay") or (i % 5 in (1, 3) and fam not in fit_all)
        seqs[name] = {"fam": fam, "acts": D[k].astype(np.float64), "runs": np.array([dm.add_stepavg(r) for r in D["run/" + name].astype(np.float64)]),
                      "own": D["own/" + name].astype(np.float64) if "own/" + name in D.files else None, "held": held}
    return seqs


def ratios_disp(traj, runs):
    """Worst ratio per quantity over CHECK steps (and the per-step ratios)."""
    T = len(runs[0]) - 1
    ds = np.array([dm.disp(r) for r in runs])  # (8, T+1, 3)
    mine = dm.disp(traj)
    out = []
    for t in CHECK:
        if t > T:
            continue
        med = np.median(ds[:, t], 0)
        half = (ds[:, t].max(0) - ds[:, t].min(0)) / 2
        tol = np.maximum.reduce([0.2 * np.abs(med), np.full(3, 0.05), half])
        out.append(np.abs(mine[t] - med) / tol)
    return np.array(out)  # (nchecks, 3)


def evaluate(model, seqs):
    res = {}
    for name, s in seqs.items():
        traj = model.rollout(s["acts"])
        r = ratios_disp(traj, s["runs"])
        e = {"fam": s["fam"], "held": s["held"], "disp_worst": float(r.max()), "disp_by_q": r.max(0).tolist()}
        if s["own"] is not None:
            p, q = dm.path_turn(traj)
            po, qo = dm.path_turn(s["own"])
            pt8 = np.array([dm.path_turn(x) for x in s["runs"]])
            pm, qm = np.median(pt8, 0)
            e.update(path=p, turn=q, path_own=po, turn_own=qo, path_med8=pm, turn_med8=qm,
                     path_ratio=abs(p / po - 1) / 0.1, turn_ratio=abs(q / qo - 1) / 0.1,
                     path_ratio_med8=abs(p / pm - 1) / 0.1, turn_ratio_med8=abs(q / qm - 1) / 0.1)
        res[name] = e
    return res


def table(res):
    fams = sorted({e["fam"] for e in res.values()})
    lines = ["| family | split | n | worst disp ratio | median disp ratio | worst fwd / left / yaw |",
             "|---|---|---|---|---|---|"]
    for f in fams:
        for held in (False, True):
            es = [e for e in res.values() if e["fam"] == f and e["held"] == held]
            if not es:
                continue
            w = [e["disp_worst"] for e in es]
            q = np.max([e["disp_by_q"] for e in es], 0)
            lines.append(f"| {f} | {'held out' if held else 'fitted'} | {len(es)} | {max(w):.2f} | {np.median(w):.2f} | "
                         f"{q[0]:.2f} / {q[1]:.2f} / {q[2]:.2f} |")
    lines.append("")
    lines.append("| replay family | n | path ratio worst / median (vs own) | turn ratio worst / median (vs own) | path worst (vs med8) | turn worst (vs med8) |")
    lines.append("|---|---|---|---|---|---|")
    for f in fams:
        es = [e for e in res.values() if e["fam"] == f and "path_ratio" in e]
        if not es:
            continue
        pr = [e["path_ratio"] for e in es]; tr = [e["turn_ratio"] for e in es]
        lines.append(f"| {f} | {len(es)} | {max(pr):.2f} / {np.median(pr):.2f} | {max(tr):.2f} / {np.median(tr):.2f} | "
                     f"{max(e['path_ratio_med8'] for e in es):.2f} | {max(e['turn_ratio_med8'] for e in es):.2f} |")
    return "\n".join(lines)


def summary(res):
    out = {}
    for held in (False, True):
        es = [e for e in res.values() if e["held"] == held and not e["fam"].startswith("replay")]
        out["held" if held else "fitted"] = {"worst": max(e["disp_worst"] for e in es),
                                              "median": float(np.median([e["disp_worst"] for e in es])),
                                              "frac_pass": float(np.mean([e["disp_worst"] <= 1 for e in es]))}
    for f in ("replay_pinom", "replay_pursuit"):
        es = [e for e in res.values() if e["fam"] == f]
        out[f] = {"path_worst": max(e["path_ratio"] for e in es), "turn_worst": max(e["turn_ratio"] for e in es),
                  "path_median": float(np.median([e["path_ratio"] for e in es])),
                  "turn_median": float(np.median([e["turn_ratio"] for e in es]))}
    return out


def main():
    p = argparse.ArgumentParser()
    p.add_argument("--spec", default="{}")
    p.add_argument("--name", default="model")
    p.add_argument("--save", default="")
    p.add_argument("--data", default="data_car.npz")
    p.add_argument("--extra", default="", help="comma list of further recordings (e.g. data_car_interior.npz)")
    p.add_argument("--quiet", action="store_true")
    p.add_argument("--fit-on", default="mean", choices=["mean", "all"],
                   help="mean: fit on the mean over the 8 headings of each fitted sequence's velocity trajectory "
                        "(the heading-to-heading jitter averages out); all: on every heading's own trajectory")
    p.add_argument("--dad", type=int, default=0, help="Data-as-Demonstrator iterations after the one-step fit")
    p.add_argument("--worst", type=int, default=0, help="list the N worst held-out sequences")
    p.add_argument("--fit-all", default="", help="comma list of families fitted whole (e.g. calib,const: "
                                                  "nudge's own calibration sets)")
    args = p.parse_args()
    seqs = load(args.data, [e for e in args.extra.split(",") if e], [f for f in args.fit_all.split(",") if f])
    spec = dm.Spec(**json.loads(args.spec))
    model = dm.Model(spec)
    fit = [s for s in seqs.values() if not s["held"]]
    if args.fit_on == "all":
        runs = [r for s in fit for r in s["runs"]]
        acts = [s["acts"] for s in fit for _ in s["runs"]]
    else:
        runs = [s["runs"].mean(0) for s in fit]
        acts = [s["acts"] for s in fit]
    rmse, rms = model.fit(runs, acts)
    if args.dad:
        rmse, rms = model.dad(runs, acts, args.dad)
    res = evaluate(model, seqs)
    summ = summary(res)
    print(f"## {args.name}: spec {json.dumps(spec.to_json())}, {len(model.names)} features, "
          f"one-step RMSE {rmse:.4f} of target RMS {rms:.4f} (scaled units)")
    print(json.dumps(summ))
    if not args.quiet:
        print(table(res))
    if args.worst:
        for n, e in sorted(res.items(), key=lambda kv: -kv[1]["disp_worst"])[:args.worst]:
            print(n, "held" if e["held"] else "fit", round(e["disp_worst"], 2), np.round(e["disp_by_q"], 2).tolist(),
                  np.round(seqs[n]["acts"][0], 3).tolist())
    if args.save:
        with open(args.save, "w") as f:
            json.dump({"name": args.name, **model.to_json(), "summary": summ}, f)
        with open(args.save.replace(".json", "_results.json"), "w") as f:
            json.dump(res, f)


if __name__ == "__main__":
    main()
