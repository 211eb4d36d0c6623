"""SPH divergence (Wendland C2, h = 1.5 dx, fluid sources) of each
checkpoint of the square array, targets farther than 2h + 0.05 from the body."""
import sys, h5py, numpy as np
from scipy.spatial import cKDTree
L = 4.0
def div(path, dx=0.1, hdx=1.5):
    P = h5py.File(path)['particles']; fl = P['kind'][:] == 0
    pos = P['pos'][:][fl]; vel = P['vel'][:][fl]; V = (P['m'][:] / P['rho'][:])[fl]
    h = hdx * dx; R = 2 * h
    t = cKDTree(pos, boxsize=[L, L]); pr = t.query_pairs(R, output_type='ndarray')
    i, j = pr[:, 0], pr[:, 1]
    rij = ((pos[i] - pos[j] + L / 2) % L) - L / 2; r = np.linalg.norm(rij, axis=1); q = r / h
    ad = 7.0 / (4 * np.pi * h * h)
    dw = ad * (-5.0 * q) * (1 - q / 2) ** 3 / h
    gi = (dw / np.maximum(r, 1e-12))[:, None] * rij
    du = vel[j] - vel[i]
    d = np.zeros(len(pos))
    np.add.at(d, i, V[j] * (du * gi).sum(1)); np.add.at(d, j, V[i] * (du * gi).sum(1))
    rel = pos - 2.0
    far = np.maximum(np.abs(rel[:, 0]), np.abs(rel[:, 1])) - 0.5 > R + 0.05
    return np.sqrt((d[far] ** 2).mean())
for p in sys.argv[1:]:
    print(p, f"{div(p):.4e}")
