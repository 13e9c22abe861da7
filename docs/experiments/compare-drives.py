"""Per-drive comparison of `rewag eval c1` runs (docs/experiments/no-compass.md).

python3 compare-drives.py BASE.md RUN.md [RUN.md ...]: for the drives BASE
converges on, how many each RUN converges on, their convergence frames side
by side, final errors and (from RUN.log beside RUN.md) final heading errors.
"""
import re,sys
def rows(p):
    d={}
    for l in open(p):
        m=re.match(r"\| C-1-like, drive (\d+)\s*\|\s*([\d.]+)\s*\|\s*([\d.]+)\s*\|\s*([\d–]+)\s*\|",l)
        if m: d[int(m[1])]=(float(m[2]), None if m[4]=='–' else int(m[4]))
    return d
def headings(p):
    d={}
    for l in open(p):
        m=re.match(r"C-1-like, drive (\d+): final heading error ([\d.]+)",l)
        if m: d[int(m[1])]=float(m[2])
    return d
base=rows(sys.argv[1])
for p in sys.argv[2:]:
    r=rows(p); h=headings(p.replace('.md','.log'))
    both=[k for k in base if base[k][1] is not None]
    conv=[k for k in both if r[k][1] is not None]
    ratio=sorted(r[k][1]/base[k][1] for k in conv)
    import statistics as st
    print(p, f"of {len(both)} compass-converged: {len(conv)} ({100*len(conv)/len(both):.0f}%), conv frames mean {st.mean(r[k][1] for k in conv):.0f} vs {st.mean(base[k][1] for k in conv):.0f} with compass (ratio of means {st.mean(r[k][1] for k in conv)/st.mean(base[k][1] for k in conv):.2f}), median ratio {st.median(ratio):.2f}; final error median {st.median(r[k][0] for k in conv):.1f} vs {st.median(base[k][0] for k in conv):.1f}; heading err median {st.median(h[k] for k in conv):.1f}, within 5: {sum(h[k]<=5 for k in conv)}/{len(conv)}")
