#!/bin/bash
# Restart a developed run at CFL 0.2 and 0.1 side by side (one thread each) and
# print the window statistics: the time-step test of docs/numerics.md.
# usage: restart_sweep.sh BASE_RUN_DIR NAME T_END WINDOW_START [--set key=value ...]
# binary: $ISPH (default target/release/isph)
set -e
B=$1; name=$2; t_end=$3; start=$4; shift 4
ISPH=${ISPH:-target/release/isph}
for c in 0.2 0.1; do
  (d=${name}_$c; rm -rf "$d"; mkdir -p "$d"
   cp "$B"/case.resolved.ron "$B"/forces.csv "$B"/series.csv "$(ls "$B"/checkpoint_*.h5 | tail -1)" "$d"/
   RAYON_NUM_THREADS=1 "$ISPH" resume "$d" --quiet --set t_end="$t_end" --set analysis.start="$start" \
     --set time.cfl=$c "$@" > "$d.log" 2>&1) &
done
wait
for c in 0.2 0.1; do
  python3 -c "
import json; s = json.load(open('${name}_$c/summary.json')); m = s['metrics']
print('$name CFL $c', s['steps'], 'steps', ' '.join(f'{k}={m[k]:.4f}' for k in
      ['cd_mean', 'cd_mean_pairsum', 'cl_rms', 'recirculation_length_mean']))"
done
