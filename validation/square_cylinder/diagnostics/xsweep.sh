#!/bin/bash
# Cross-restart sweep on the fast walled bed (docs/numerics.md, twelfth session):
# from the newest checkpoint of wpf_0.2 (walls_periodic.ron run fast at CFL 0.2
# to t = 150, see README.md) at CFL 0.2 and 0.1 side by side to t = 185 with one
# setting changed; prints the flow rate per 5 time units from t = 150.
# usage: xsweep.sh NAME [--set key=value ...]; binary: $ISPH
ISPH=${ISPH:-target/release/isph}
name=$1; shift
for c in 0.2 0.1; do
  (d=x_${name}_$c; ck=$(ls wpf_0.2/checkpoint_*.h5 | tail -1); rm -rf $d; mkdir $d; cp wpf_0.2/case.resolved.ron wpf_0.2/series.csv wpf_0.2/forces.csv $ck $d/
   RAYON_NUM_THREADS=1 "$ISPH" resume $d --quiet --set t_end=185 --set analysis.start=155 --set time.cfl=$c "$@" > $d.log 2>&1) &
done
wait
for c in 0.2 0.1; do
  awk -F, -v d=x_${name}_$c 'NR>1 && $2>150{k=int(($2-150)/5); s[k]+=$6; n[k]++} END{printf "%-22s flow rate per 5 from t=150: ", d; for(i=0;i<7;i++) if(n[i]) printf "%.3f ", s[i]/n[i]; print ""}' x_${name}_$c/series.csv
done
