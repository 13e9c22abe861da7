"""One row per model of `rewag eval pose` output (docs/experiments/pose-ablation.md).

python3 pose-table.py RUN.md [RUN.md ...]: for each model in each run,
drives converged, final error median over all drives, mean convergence
frame of the converged, mean average error; then, drive by drive, on how
many the pose-aware model ends closer than each other model.
"""
import re, statistics as st, sys

ROW = re.compile(r"\| C-1, (.+?), drive (\d+)\s*\|\s*([\d.]+)\s*\|\s*([\d.]+)\s*\|\s*([\d–]+)\s*\|\s*([\d.]+)\s*\|")

for path in sys.argv[1:]:
    runs = {}
    for line in open(path):
        m = ROW.match(line)
        if m:
            conv = None if m[5] == "–" else int(m[5])
            runs.setdefault(m[1], {})[int(m[2])] = (float(m[3]), conv, float(m[6]))
    print(path)
    for name, d in runs.items():
        conv = [v[1] for v in d.values() if v[1] is not None]
        print(f"  {name:14} {len(conv)} of {len(d)} converged, final error median {st.median(v[0] for v in d.values()):.1f} m, "
              f"convergence {st.mean(conv):.0f} frames, average error {st.mean(v[2] for v in d.values()):.1f} m")
    base = runs.get("pose-aware", {})
    for name, d in runs.items():
        if name != "pose-aware" and base:
            closer = sum(base[k][0] < d[k][0] for k in base if k in d)
            print(f"  pose-aware ends closer than {name} on {closer} of {len(base)}")
