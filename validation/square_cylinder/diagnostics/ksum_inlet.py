"""Growth of the kernel-sum deviation behind the inlet of open_periodic.ron (docs/numerics.md, twelfth session).

rms of 1 - k_a/s0 (as ksum_open.py) per 0.4 D band from x = 0.2 to 3.4,
averaged over the two checkpoints kept in each run directory.
Usage: python ksum_inlet.py RUN_DIR [RUN_DIR ...].
"""
import glob
import sys

import h5py
import numpy as np
from scipy.spatial import cKDTree

from kernelsum import deviation

import h5py, numpy as np, sys, glob
from scipy.spatial import cKDTree
S = 0.3; h = 0.15
for d in sys.argv[1:]:
    out = []
    for fn in sorted(glob.glob(d + '/checkpoint_*.h5')):
        P = h5py.File(fn, 'r')['particles']; k = P['kind'][:]; r = P['pos'][:]
        img = np.concatenate([r, r + [0, 4.0], r - [0, 4.0]]); t = cKDTree(img)
        row = []
        for lo in np.arange(0.2, 3.01, 0.4):
            sel = (k == 0) & (r[:, 0] > lo) & (r[:, 0] < lo + 0.4)
            q = r[sel]
            dev = deviation(q, img, t)
            row.append(np.sqrt((dev ** 2).mean()) * 100)
        out.append(row)
    m = np.mean(out, axis=0)
    print(d, 'rms 1-k/s0 (%) per 0.4 D from x = 0.2 (mean of the last two checkpoints):', ' '.join(f'{v:.3f}' for v in m))
