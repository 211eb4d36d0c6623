"""SPH divergence of a checkpoint's velocity at its positions (Wendland C2,
h = 1.5 dx, support 2h, V = m/rho), fluid targets away from the body and the
walls (fluid sources only, so targets need a full support of fluid)."""
import sys, h5py, numpy as np
from scipy.spatial import cKDTree
def div(path, dx=0.1, hdx=1.5):
    f = h5py.File(path); P = f['particles']
    kind = P['kind'][:]; fl = kind == 0
    pos = P['pos'][:][fl]; vel = P['vel'][:][fl]; V = (P['m'][:] / P['rho'][:])[fl]
    p = P['p'][:][fl]
    h = hdx * dx; R = 2 * h
    t = cKDTree(pos)
    pr = t.query_pairs(R, output_type='ndarray')
    i, j = pr[:, 0], pr[:, 1]
    rij = pos[i] - pos[j]; r = np.linalg.norm(rij, axis=1); q = r / h
    ad = 7.0 / (4 * np.pi * h * h)
    # Wendland C2 in 2-D: W = ad (1-q/2)^4 (2q+1), dW/dr = ad * (-5 q)(1-q/2)^3 / h
    dw = ad * (-5.0 * q) * (1 - q / 2) ** 3 / h
    gi = (dw / np.maximum(r, 1e-12))[:, None] * rij  # grad_i W_ij
    du = vel[j] - vel[i]
    d = np.zeros(len(pos))
    np.add.at(d, i, V[j] * (du * gi).sum(1))
    np.add.at(d, j, V[i] * ((-du) * (-gi)).sum(1))
    out = {}
    boxes = {'nearwake': (13.3, 16, 3.0, 5.0), 'wake': (16, 25, 2.0, 6.0), 'upstream': (3, 11, 1.0, 7.0)}
    for name, (x0, x1, y0, y1) in boxes.items():
        m = (pos[:, 0] > x0) & (pos[:, 0] < x1) & (pos[:, 1] > y0) & (pos[:, 1] < y1)
        out[name] = (np.sqrt((d[m] ** 2).mean()), np.abs(d[m]).max())
    return f.attrs['time'], f.attrs['last_dt'], out
for path in sys.argv[1:]:
    t, dt, o = div(path)
    print(path.split('/')[-2], f"t={t:.2f} dt={dt:.4f}", ' '.join(f"{k}: rms {a:.3e} max {b:.3e}" for k, (a, b) in o.items()))
