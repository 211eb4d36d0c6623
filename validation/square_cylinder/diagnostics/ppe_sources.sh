#!/bin/bash
# Net PPE source per 0.5 D band along x, step by step (docs/numerics.md, twelfth
# session). Needs a binary built with ppe_sources.patch applied (git apply; it
# applies to 41c8a80 and prints DIAGP/DIAGB lines when ISPH_DIAG_P is set).
# Resumes the oldest checkpoint of BASE to T_END and prints the sd of the
# inlet-to-outlet pressure difference and the step-to-step sd of the net
# source in each band (last two: the first and last 0.1 D of the fluid).
# usage: ppe_sources.sh BASE NAME T_END [--set key=value ...]; binary: $ISPH
ISPH=${ISPH:-target/release/isph}
B=$1; name=$2; te=$3; shift 3
ck=$(ls $B/checkpoint_*.h5 | head -1); rm -rf $name; mkdir $name; cp $B/case.resolved.ron $B/series.csv $ck $name/
ISPH_DIAG_P=1 RAYON_NUM_THREADS=1 "$ISPH" resume $name --quiet --set t_end=$te "$@" 2>&1 | grep DIAG > $name.diagb
python3 - $name.diagb <<'PY'
import sys, statistics as st
L = open(sys.argv[1]).read().split('\n')
rows = [list(map(float, l.split()[2:])) for l in L if l.startswith('DIAGB')]
pr = [float(l.split()[4]) for l in L if l.startswith('DIAGP ')]
nb = len(rows[0])
out = []
for k in range(nb):
    v = [r[k] for r in rows]; d = [b - a for a, b in zip(v, v[1:])]
    lab = f'{k*0.5:.1f}' if k < nb - 2 else ('in0.1' if k == nb - 2 else 'out0.1')
    out.append(f'{lab}:{st.pstdev(d):.2f}')
dp = [b - a for a, b in zip(pr, pr[1:])]
print(sys.argv[1], 'p_out-p_in sd', round(st.pstdev(pr), 3), 'step-diff sd of the net source per bin:', ' '.join(out))
PY
