"""Collects the variant summaries printed by fit_eval.py (sweep*.log, best*.md) into one table.
    python3 ablation.py"""
import json, glob, re
rows = []
for f in sorted(glob.glob("sweep*.log")) + ["best_no_interior.md", "best_interior.md"]:
    lines = open(f).read().splitlines()
    for i, l in enumerate(lines):
        if l.startswith("## "):
            spec = json.loads(re.search(r"spec (\{.*\}), \d+ features", l).group(1))
            nf = int(re.search(r"(\d+) features", l).group(1))
            s = json.loads(lines[i + 1])
            fit_on = "all headings" if f in ("sweep1.log", "sweep2.log") else "heading mean"
            dad = 3 if (f in ("sweep7.log",) or f.startswith("best") or "dad3" in l) else (1 if "dad1" in l else 0)
            rows.append((f, spec, nf, fit_on, dad, s))
def short(spec):
    t = []
    t.append("state " + ",".join(spec["state"]))
    t.append(f"tensor {spec['tensor']['u']}x s{spec['tensor']['s']}" if spec.get("tensor") else f"poly deg {spec['degree']}")
    if spec["history"]: t.append("history 1")
    if spec["tanh_eps"]: t.append(f"tanh {spec['tanh_eps']}")
    if spec.get("slip"): t.append("slip feats")
    if spec["ridge"] != 1e-6: t.append(f"ridge {spec['ridge']}")
    return "; ".join(t)
print("| source | model | feats | fit on | DAD it. | fitted worst / median / pass | held-out worst / median / pass | π_nom replay path / turn worst | pursuit replay path / turn worst |")
print("|---|---|---|---|---|---|---|---|---|")
g = lambda x: "nan" if x != x else f"{x:.2f}"
for f, spec, nf, fo, dad, s in rows:
    a, b, p, q = s["fitted"], s["held"], s["replay_pinom"], s["replay_pursuit"]
    print(f"| {f} | {short(spec)} | {nf} | {fo} | {dad} | {g(a['worst'])} / {g(a['median'])} / {a['frac_pass']:.0%} | "
          f"{g(b['worst'])} / {g(b['median'])} / {b['frac_pass']:.0%} | {g(p['path_worst'])} / {g(p['turn_worst'])} | {g(q['path_worst'])} / {g(q['turn_worst'])} |")
