import sys, h5py, numpy as np, glob
def load(path):
    P = h5py.File(path)['particles']; fl = P['kind'][:] == 0
    ids = P['id'][:][fl]; o = np.argsort(ids)
    return P['vel'][:][fl][o], P['p'][:][fl][o]
for d in sys.argv[1:]:
    files = ['d0.2b/checkpoint_0000010362.h5'] + sorted(glob.glob(d + '/keep/*.h5'))
    V = [load(f) for f in files]
    du = [V[k + 1][0] - V[k][0] for k in range(len(V) - 1)]
    rms = [np.sqrt((x ** 2).sum(1).mean()) for x in du]
    corr = [(du[k] * du[k + 1]).sum() / np.sqrt((du[k] ** 2).sum() * (du[k + 1] ** 2).sum()) for k in range(len(du) - 1)]
    pr = [np.sqrt(((v[1] - v[1].mean()) ** 2).mean()) for v in V[1:]]
    print(d, 'kick rms', ' '.join(f'{r:.3e}' for r in rms), '| corr of successive kicks', ' '.join(f'{c:+.3f}' for c in corr), '| rms p', ' '.join(f'{x:.3e}' for x in pr))
