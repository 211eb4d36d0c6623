"""One step from the same state at several Δt: pressure p·Δt (the impulse
per unit density) split into its local mean and particle-scale part, and
the velocity change of the step, against the state before."""
import sys, h5py, numpy as np
from scipy.spatial import cKDTree
def load(path):
    P = h5py.File(path)['particles']
    fl = P['kind'][:] == 0
    ids = P['id'][:][fl]; o = np.argsort(ids)
    return {k: P[k][:][fl][o] for k in ['pos', 'vel', 'p']}, ids[o]
def smooth(pos, f, dx=0.1, R=2.6):
    t = cKDTree(pos, boxsize=[4.0, 4.0]); pr = t.query_pairs(R * dx, output_type='ndarray')
    d = np.linalg.norm(((pos[pr[:, 0]] - pos[pr[:, 1]] + 2) % 4) - 2, axis=1) / (R * dx)
    w = (1 - d) ** 4 * (1 + 4 * d)
    ws = np.ones(len(f)); fs = f.copy()
    np.add.at(ws, pr[:, 0], w); np.add.at(ws, pr[:, 1], w)
    np.add.at(fs, pr[:, 0], w[:, None] * f[pr[:, 1]] if f.ndim > 1 else w * f[pr[:, 1]])
    np.add.at(fs, pr[:, 1], w[:, None] * f[pr[:, 0]] if f.ndim > 1 else w * f[pr[:, 0]])
    return fs / (ws[:, None] if f.ndim > 1 else ws)
base, ib = load(sys.argv[1])
for path in sys.argv[2:]:
    dt = float(path.split('_')[1].split('/')[0])
    s, i = load(path)
    assert (i == ib).all()
    p = s['p'] - s['p'].mean()
    pn = p - smooth(s['pos'], p)
    du = s['vel'] - base['vel']
    dun = du - smooth(s['pos'], du)
    print(f"dt={dt:.4f}: rms p {np.sqrt((p**2).mean()):.3e}  rms p_noise {np.sqrt((pn**2).mean()):.3e}  p_noise*dt {np.sqrt((pn**2).mean())*dt:.3e}  |du| rms {np.sqrt((du**2).sum(1).mean()):.3e}  du_noise rms {np.sqrt((dun**2).sum(1).mean()):.3e}")
