"""Kernel-sum deviation 1 - k_a/s0 shared by the ksum_*.py diagnostics (docs/numerics.md, twelfth session).

k_a = sum_b V_b W_ab with the 2-D Wendland C2 kernel (h = 0.15, support 2h,
V_b = 0.01 at D/dx = 10) over the given sources; s0 is the same sum on the
square lattice.
"""
import numpy as np
from scipy.spatial import cKDTree

H = 0.15
SUPPORT = 2.0 * H
VOLUME = 0.01


def wendland_c2(q):
    return 7.0 / (4.0 * np.pi * H * H) * np.where(q < 2, (1 - q / 2) ** 4 * (1 + 2 * q), 0.0)


_g = np.arange(-5, 6) * 0.1
_X, _Y = np.meshgrid(_g, _g)
S0 = (VOLUME * wendland_c2(np.hypot(_X, _Y) / H)).sum()


def deviation(points, sources, tree=None):
    """1 - k/s0 at each of `points` with `sources` (fluid, images, buffers)."""
    tree = tree if tree is not None else cKDTree(sources)
    nb = tree.query_ball_point(points, SUPPORT)
    ks = np.array([(VOLUME * wendland_c2(np.linalg.norm(sources[j] - x, axis=1) / H)).sum() for x, j in zip(points, nb)])
    return 1 - ks / S0
