"""Zone changes (bisector partition of the square's exterior, within the
reach 2h = 0.3 of the surface) between consecutive checkpoints, and the
particles that stay within 0.02 of a bisector."""
import sys, h5py, numpy as np, glob
def load(path):
    P = h5py.File(path)['particles']; fl = P['kind'][:] == 0
    ids = P['id'][:][fl]; o = np.argsort(ids)
    return P['pos'][:][fl][o]
def zone(pos, c=2.0, a=0.5, reach=0.3):
    rel = pos - c
    d = np.maximum(np.abs(rel[:, 0]), np.abs(rel[:, 1])) - a
    z = np.where(np.abs(rel[:, 0]) >= np.abs(rel[:, 1]), np.sign(rel[:, 0]) * 1, np.sign(rel[:, 1]) * 2)
    return np.where(d < reach, z, 0), np.abs(np.abs(rel[:, 0]) - np.abs(rel[:, 1])), d < reach
for d in sys.argv[1:]:
    files = ['d0.2b/checkpoint_0000010362.h5'] + sorted(glob.glob(d + '/keep/*.h5'))
    Z = [zone(load(f)) for f in files]
    ch = [int(((Z[k][0] != Z[k + 1][0]) & (Z[k][0] != 0) & (Z[k + 1][0] != 0)).sum()) for k in range(len(Z) - 1)]
    near = [int(((z[1] < 0.02) & z[2]).sum()) for z in Z]
    print(d, 'zone changes per step', ch, '| within 0.02 of a bisector', near)
