"""Kernel-sum deviation 1 - k_a/s0 of an open_periodic.ron checkpoint (docs/numerics.md, twelfth session).

As ksum_walls.py, with the buffers as sources and the period 4 in y; mean and
rms over the fluid upstream of the body (0.4 < x < 2.5) and downstream
(7 < x < 11.5). Usage: python ksum_open.py RUN_DIR [RUN_DIR ...].
"""
import h5py, numpy as np, sys, glob
from scipy.spatial import cKDTree
S = 0.3; h = 0.15
def w2(q):
    return 7.0 / (4.0 * np.pi * h * h) * np.where(q < 2, (1 - q / 2) ** 4 * (1 + 2 * q), 0.0)
g = np.arange(-5, 6) * 0.1
X, Y = np.meshgrid(g, g); s0 = (0.01 * w2(np.hypot(X, Y) / h)).sum()
for d in sys.argv[1:]:
    fn = sorted(glob.glob(d + '/checkpoint_*.h5'))[-1]
    P = h5py.File(fn, 'r')['particles']; k = P['kind'][:]; r = P['pos'][:]   # fluid and buffers
    img = np.concatenate([r, r + [0, 4.0], r - [0, 4.0]])
    t = cKDTree(img)
    for lo, hi in [(0.4, 2.5), (7.0, 11.5)]:
        sel = (k == 0) & (r[:, 0] > lo) & (r[:, 0] < hi)
        q = r[sel]
        nb = t.query_ball_point(q, S)
        ks = np.array([(0.01 * w2(np.linalg.norm(img[j] - x, axis=1) / h)).sum() for x, j in zip(q, nb)])
        dev = 1 - ks / s0
        print(f"{d}: x in ({lo}, {hi}): 1-k/s0 mean {dev.mean()*100:.3f} %, rms {np.sqrt((dev**2).mean())*100:.3f} %")
