"""Particle layering next to the walls of walls_periodic.ron (docs/numerics.md, twelfth session).

Fluid particles away from the body (x < 1 or x > 7) counted per 0.05-wide band
of distance from the nearer wall (walls at y = 0 and y = 4), relative to the
mean density (100 particles per unit area at D/dx = 10), and their mean u_x per
band. Usage: python walllayers.py RUN_DIR [RUN_DIR ...] (newest checkpoint).
"""
import glob
import sys

import h5py
import numpy as np

for d in sys.argv[1:]:
    fn = sorted(glob.glob(d + "/checkpoint_*.h5"))[-1]
    P = h5py.File(fn, "r")["particles"]
    r, u, kind = P["pos"][:], P["vel"][:], P["kind"][:]
    f = (kind == 0) & ((r[:, 0] > 7.0) | (r[:, 0] < 1.0))
    y = np.minimum(r[f, 1], 4.0 - r[f, 1])
    edges = np.arange(0.0, 0.61, 0.05)
    n = np.histogram(y, edges)[0]
    s = np.histogram(y, edges, weights=u[f, 0])[0]
    # two walls, 6 units of length (x < 1 and 7 < x < 12), band 0.05, 100 per unit area
    print(d, "count per band / mean:", np.round(n / (2 * 6 * 0.05 * 100), 3))
    print(d, "mean u_x per band:   ", np.round(s / np.maximum(n, 1), 3))
