"""Kernel-sum deviation 1 - k_a/s0 of an open_periodic.ron checkpoint (docs/numerics.md, twelfth session).

As ksum_walls.py, with the buffers as sources and the period 4 in y; mean and
rms over the fluid upstream of the body (0.4 < x < 2.5) and downstream
(7 < x < 11.5). Usage: python ksum_open.py RUN_DIR [RUN_DIR ...].
"""
import glob
import sys

import h5py
import numpy as np
from scipy.spatial import cKDTree

from kernelsum import deviation

for d in sys.argv[1:]:
    fn = sorted(glob.glob(d + '/checkpoint_*.h5'))[-1]
    P = h5py.File(fn, 'r')['particles']; k = P['kind'][:]; r = P['pos'][:]   # fluid and buffers
    img = np.concatenate([r, r + [0, 4.0], r - [0, 4.0]])
    t = cKDTree(img)
    for lo, hi in [(0.4, 2.5), (7.0, 11.5)]:
        sel = (k == 0) & (r[:, 0] > lo) & (r[:, 0] < hi)
        q = r[sel]
        dev = deviation(q, img, t)
        print(f"{d}: x in ({lo}, {hi}): 1-k/s0 mean {dev.mean()*100:.3f} %, rms {np.sqrt((dev**2).mean())*100:.3f} %")
