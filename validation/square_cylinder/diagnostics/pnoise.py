"""Particle-scale pressure noise (p minus its Wendland-weighted local mean
over 2.6 dx) against the distance from the square body's surface."""
import sys, h5py, numpy as np
from scipy.spatial import cKDTree
def pressure_noise(path, dx=0.1, R=2.6):
    """Fluid positions and p minus its local kernel mean."""
    f = h5py.File(path); P = f['particles']
    fl = P['kind'][:] == 0
    pos = P['pos'][:][fl]; p = P['p'][:][fl]
    t = cKDTree(pos); pr = t.query_pairs(R * dx, output_type='ndarray')
    d = np.linalg.norm(pos[pr[:, 0]] - pos[pr[:, 1]], axis=1) / (R * dx)
    w = (1 - d) ** 4 * (1 + 4 * d)
    ws = np.ones(len(p)); ps = p.copy()
    np.add.at(ws, pr[:, 0], w); np.add.at(ws, pr[:, 1], w)
    np.add.at(ps, pr[:, 0], w * p[pr[:, 1]]); np.add.at(ps, pr[:, 1], w * p[pr[:, 0]])
    return pos, p - ps / ws
def run(path, c=(12.5, 4.0), half=0.5):
    pos, n = pressure_noise(path)
    dist = np.maximum(np.abs(pos[:, 0] - c[0]), np.abs(pos[:, 1] - c[1])) - half
    edges = [0, 0.1, 0.2, 0.3, 0.5, 1, 2, 4]
    out = []
    for a, b in zip(edges[:-1], edges[1:]):
        m = (dist >= a) & (dist < b) & (pos[:, 1] > 0.5) & (pos[:, 1] < 7.5)
        out.append(np.sqrt((n[m] ** 2).mean()))
    return out
if __name__ == '__main__':
    print('bins (distance from surface, D):', '0-.1 .1-.2 .2-.3 .3-.5 .5-1 1-2 2-4')
    for path in sys.argv[1:]:
        print(path.split('/')[-2], ' '.join(f'{v:.3e}' for v in run(path)))
