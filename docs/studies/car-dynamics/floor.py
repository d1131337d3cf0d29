"""Noise floor: how MuJoCo itself scores under the same measures.
(a) 'single heading': each heading's own run against the median over the 8
    (worst over the 8 headings), (b) 'ensemble mean': the pose integrated from
    the mean over headings of the step-average velocities (what a perfect
    deterministic model of the heading-averaged motion would produce).
    $PY floor.py"""
import numpy as np, json
import fit_eval as fe, dynmodel as dm
seqs = fe.load()
rows = {}
for n, s in seqs.items():
    R = s["runs"]
    single = max(fe.ratios_disp(r, R).max() for r in R)
    m = R[:, :, 9:12].mean(0)
    x = y = h = 0.0; traj = [[0, 0, 0]]
    for t in range(1, len(m)):
        x, y, h = dm.integrate(x, y, h, m[t], m[t]); traj.append([x, y, h])
    traj = np.array(traj)
    e = {"fam": s["fam"], "single": float(single), "mean": float(fe.ratios_disp(traj, R).max())}
    if s["own"] is not None:
        p, q = dm.path_turn(traj); po, qo = dm.path_turn(s["own"])
        pt8 = np.array([dm.path_turn(r) for r in R])
        e.update(mean_path=abs(p / po - 1) / 0.1, mean_turn=abs(q / qo - 1) / 0.1,
                 h8_path=float(np.max(np.abs(pt8[:, 0] / po - 1)) / 0.1), h8_turn=float(np.max(np.abs(pt8[:, 1] / qo - 1)) / 0.1))
    rows[n] = e
print("| family | n | single heading vs median: worst / median | ensemble-mean trajectory: worst / median |")
print("|---|---|---|---|")
for f in sorted({e["fam"] for e in rows.values()}):
    es = [e for e in rows.values() if e["fam"] == f]
    a = [e["single"] for e in es]; b = [e["mean"] for e in es]
    print(f"| {f} | {len(es)} | {max(a):.2f} / {np.median(a):.2f} | {max(b):.2f} / {np.median(b):.2f} |")
print()
print("| replays | ensemble-mean path ratio worst/median | ensemble-mean turn ratio worst/median | other 8 headings vs own: path worst | turn worst |")
print("|---|---|---|---|---|")
for f in ("replay_pinom", "replay_pursuit"):
    es = [e for e in rows.values() if e["fam"] == f]
    g = lambda k: [e[k] for e in es]
    print(f"| {f} | {max(g('mean_path')):.2f} / {np.median(g('mean_path')):.2f} | {max(g('mean_turn')):.2f} / {np.median(g('mean_turn')):.2f} | {max(g('h8_path')):.2f} | {max(g('h8_turn')):.2f} |")
