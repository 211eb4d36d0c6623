"""Kernel-sum deviation 1 - k_a/s0 of a walls_periodic.ron checkpoint (docs/numerics.md, twelfth session).

k_a = sum_b V_b W_ab (Wendland C2, h = 0.15, D/dx = 10) over the fluid and its
mirror images at the walls y = 0 and y = 4 (periodic in x, period 12), s0 the
same sum on the square lattice; mean and rms over the fluid away from the body
(x < 1 or x > 7), within 0.3 of a wall and in the interior.
Usage: python ksum_walls.py RUN_DIR [RUN_DIR ...] (newest checkpoint).
"""
import glob
import sys

import h5py
import numpy as np
from scipy.spatial import cKDTree

from kernelsum import deviation

for d in sys.argv[1:]:
    fn = sorted(glob.glob(d + '/checkpoint_*.h5'))[-1]
    P = h5py.File(fn, 'r')['particles']; k = P['kind'][:]; r = P['pos'][:][k == 0]
    H = 4.0
    img = np.concatenate([r, r * [1, -1], r * [1, -1] + [0, 2 * H]])
    img_p = np.concatenate([img, img + [12, 0], img - [12, 0]])  # periodic in x
    t = cKDTree(img_p)
    sel = (r[:, 0] < 1) | (r[:, 0] > 7)
    q = r[sel]
    dev = deviation(q, img_p, t)
    yw = np.minimum(q[:, 1], H - q[:, 1])
    near = yw < 0.3
    print(f"{d}: 1-k/s0 away from the body: mean {dev.mean()*100:.3f} %, rms {np.sqrt((dev**2).mean())*100:.3f} %; within 0.3 of a wall mean {dev[near].mean()*100:.3f} % rms {np.sqrt((dev[near]**2).mean())*100:.3f} %; interior mean {dev[~near].mean()*100:.3f} % rms {np.sqrt((dev[~near]**2).mean())*100:.3f} %")
