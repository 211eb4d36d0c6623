"""Particle-scale velocity noise of a checkpoint (docs/numerics.md, twelfth session).

rms over the fluid of |u_a - <u>_a|, <u>_a the Wendland-C2-weighted mean of u
over the fluid particles within the kernel support 2h (h = 0.15, D/dx = 10),
in all of the fluid, within 1.5 D of the body centre (x = 4) along x, and past
x = 8. Usage: python velnoise.py RUN_DIR [RUN_DIR ...] (the newest checkpoint
of each).
"""
import glob
import sys

import h5py
import numpy as np
from scipy.spatial import cKDTree

SUPPORT = 0.3


def wendland(q):
    return np.where(q < 1.0, (1.0 - q) ** 4 * (1.0 + 4.0 * q), 0.0)


for d in sys.argv[1:]:
    fn = sorted(glob.glob(d + "/checkpoint_*.h5"))[-1]
    P = h5py.File(fn, "r")["particles"]
    fluid = P["kind"][:] == 0
    r, u = P["pos"][:][fluid], P["vel"][:][fluid]
    pairs = cKDTree(r).query_pairs(SUPPORT, output_type="ndarray")
    a, b = pairs[:, 0], pairs[:, 1]
    w = wendland(np.linalg.norm(r[a] - r[b], axis=1) / SUPPORT)
    n = len(r)
    ws = np.ones(n)  # the particle itself, W(0) = 1
    us = u.copy()
    np.add.at(ws, a, w)
    np.add.at(ws, b, w)
    np.add.at(us, a, w[:, None] * u[b])
    np.add.at(us, b, w[:, None] * u[a])
    noise = np.linalg.norm(u - us / ws[:, None], axis=1)
    x = r[:, 0]
    rms = lambda m: np.sqrt((noise[m] ** 2).mean())
    print(f"{d}: N {n}, noise rms {rms(x == x):.4f}, near the body {rms(np.abs(x - 4.0) < 1.5):.4f}, past x = 8 {rms(x > 8.0):.4f}")
