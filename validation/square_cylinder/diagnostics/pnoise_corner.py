"""Pressure noise next to the square (within 0.1 D of the surface): near a
corner (within 0.2 D of a vertex) against mid-face, per face."""
import sys, h5py, numpy as np
from scipy.spatial import cKDTree
def run(path, c=(12.5, 4.0), half=0.5, dx=0.1, R=2.6):
    f = h5py.File(path); P = f['particles']
    fl = P['kind'][:] == 0
    pos = P['pos'][:][fl]; p = P['p'][:][fl]
    t = cKDTree(pos); pr = t.query_pairs(R * dx, output_type='ndarray')
    d = np.linalg.norm(pos[pr[:, 0]] - pos[pr[:, 1]], axis=1) / (R * dx)
    w = (1 - d) ** 4 * (1 + 4 * d)
    ws = np.ones(len(p)); ps = p.copy()
    np.add.at(ws, pr[:, 0], w); np.add.at(ws, pr[:, 1], w)
    np.add.at(ps, pr[:, 0], w * p[pr[:, 1]]); np.add.at(ps, pr[:, 1], w * p[pr[:, 0]])
    n = p - ps / ws
    rel = pos - np.array(c)
    dist = np.maximum(np.abs(rel[:, 0]), np.abs(rel[:, 1])) - half
    near = (dist >= 0) & (dist < 0.1)
    corner_d = np.min([np.hypot(rel[:, 0] - sx * half, rel[:, 1] - sy * half) for sx in (-1, 1) for sy in (-1, 1)], axis=0)
    out = {}
    out['corners'] = np.sqrt((n[near & (corner_d < 0.2)] ** 2).mean())
    mid = near & (corner_d >= 0.3)
    for name, m in {'front': rel[:, 0] < -half, 'rear': rel[:, 0] > half, 'sides': np.abs(rel[:, 1]) > half}.items():
        out[name] = np.sqrt((n[mid & m] ** 2).mean())
    return out
for path in sys.argv[1:]:
    o = run(path)
    print(path.split('/')[-2], ' '.join(f'{k}={v:.3e}' for k, v in o.items()))
