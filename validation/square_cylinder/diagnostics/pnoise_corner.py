"""Pressure noise next to the square (within 0.1 D of the surface): near a
corner (within 0.2 D of a vertex) against mid-face, per face."""
import sys, numpy as np
from pnoise import pressure_noise
def run(path, c=(12.5, 4.0), half=0.5):
    pos, n = pressure_noise(path)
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
