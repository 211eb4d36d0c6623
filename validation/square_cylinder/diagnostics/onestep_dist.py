"""Velocity change of one step from the same state, rms by distance from the
square body's surface (square array, body centred at (2, 2), side 1)."""
import sys, h5py, numpy as np
def load(path):
    P = h5py.File(path)['particles']; fl = P['kind'][:] == 0
    ids = P['id'][:][fl]; o = np.argsort(ids)
    return P['pos'][:][fl][o], P['vel'][:][fl][o]
pos0, v0 = load(sys.argv[1])
rel = pos0 - 2.0
dist = np.maximum(np.abs(rel[:, 0]), np.abs(rel[:, 1])) - 0.5
edges = [0, 0.1, 0.2, 0.3, 0.5, 1.0, 1.5]
print('bins:', ' '.join(f'{a}-{b}' for a, b in zip(edges[:-1], edges[1:])))
for path in sys.argv[2:]:
    _, v = load(path)
    du = np.sqrt(((v - v0) ** 2).sum(1))
    print(path.split('/')[0], ' '.join(f'{np.sqrt((du[(dist >= a) & (dist < b)] ** 2).mean()):.2e}' for a, b in zip(edges[:-1], edges[1:])))
