# Plot the zone field of a snapshot of docs/examples/zones/case.ron (needs h5py, numpy, matplotlib):
#   python plot_zones.py runs/zones/snap_000003.vtkhdf zones.png
import sys, h5py, numpy as np
import matplotlib
matplotlib.use("Agg")
import matplotlib.pyplot as plt
f = h5py.File(sys.argv[1], "r")
pts = f["VTKHDF/Points"][:]
zone = f["VTKHDF/PointData/zone"][:]
out = f["isph/body_outline"][:]
off = f["isph/body_outline_offsets"][:]
fig, ax = plt.subplots(figsize=(10, 4.2))
far = zone < 0
ax.scatter(pts[far, 0], pts[far, 1], s=1.2, c="0.85", linewidths=0)
near = ~far
# neighbouring segments in contrasting colours: cycle a qualitative map
cmap = plt.get_cmap("tab10")
ax.scatter(pts[near, 0], pts[near, 1], s=4, c=[cmap(z % 10) for z in zone[near]], linewidths=0)
for b in range(len(off) - 1):
    v = out[off[b]:off[b + 1], :2]
    v = np.vstack([v, v[:1]])
    ax.plot(v[:, 0], v[:, 1], "k-", lw=0.8)
    ax.plot(v[:-1, 0], v[:-1, 1], "k.", ms=2)
ax.set_aspect("equal")
ax.set_xlim(0.2, 2.0); ax.set_ylim(0.25, 0.75)
ax.set_title("Zones (segment id mod 10) of an Ellipse(0.2, 0.1) and a NACA0012 (chord 0.6, 10°), Δx = 1/60; grey: no zone")
ax.set_xlabel("x"); ax.set_ylabel("y")
fig.tight_layout()
fig.savefig(sys.argv[2], dpi=110)
print("zoned", int(near.sum()), "of", len(zone), "segments", [int(off[b+1]-off[b]) for b in range(len(off)-1)])
