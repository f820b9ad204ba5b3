#!/usr/bin/env python3
"""Reference cases for the offline tools, computed independently of the Rust code.

SPEC.md's conventions written again in NumPy, with scikit-learn's DBSCAN, scikit-image's
Bresenham line and SciPy's Dijkstra as the references, on scenes the published conformance
cases do not cover: a map not centred on the origin at another resolution, two fires, another
caution and robot height; DBSCAN with min_samples > 2 (border points); a depth PNG and a
thermal PNG of counts with a full plumb_bob model; a rectangular cost grid.

The outputs are committed under tests/data/reference/; the tests compare the binary against
them and never run this script. To regenerate (needs numpy, scipy, scikit-learn, scikit-image,
pillow):

    python3 tests/reference/make_cases.py
"""

import json
import struct
import zlib
from pathlib import Path

import numpy as np
from scipy.sparse import lil_matrix
from scipy.sparse.csgraph import dijkstra
from scipy.spatial.transform import Rotation
from skimage.draw import line
from sklearn.cluster import DBSCAN

OUT = Path(__file__).resolve().parent.parent / "data" / "reference"
SIGMA, T0, GAMMA, CHI = 5.670374419e-8, 1473.15, 0.4, 0.35


def write_ply(path, xyz, temperature=None):
    cols = [xyz[:, 0], xyz[:, 1], xyz[:, 2]] + ([temperature] if temperature is not None else [])
    data = np.stack(cols, axis=1).astype("<f4")
    props = "".join(f"property float {n}\n" for n in ["x", "y", "z", "temperature"][: data.shape[1]])
    header = f"ply\nformat binary_little_endian 1.0\nelement vertex {len(data)}\n{props}end_header\n"
    path.write_bytes(header.encode() + data.tobytes())


def write_png16(path, image):
    """A 16-bit greyscale PNG, written by hand (Pillow's 16-bit support is uneven)."""
    h, w = image.shape
    raw = b"".join(b"\x00" + image[r].astype(">u2").tobytes() for r in range(h))

    def chunk(tag, body):
        return struct.pack(">I", len(body)) + tag + body + struct.pack(">I", zlib.crc32(tag + body))

    ihdr = struct.pack(">IIBBBBB", w, h, 16, 0, 0, 0, 0)
    path.write_bytes(b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", ihdr) + chunk(b"IDAT", zlib.compress(raw)) + chunk(b"IEND", b""))


def fire_from_cluster(pts):
    lo, hi = pts.min(0), pts.max(0)
    ext = np.sort(hi - lo)[::-1]
    radius = np.hypot(ext[0], ext[1]) / 2
    return dict(x_m=float((lo[0] + hi[0]) / 2), y_m=float((lo[1] + hi[1]) / 2), radius_m=float(radius),
                power_w=float(SIGMA * 2 * np.pi * radius**2 * T0**4 * GAMMA))


def algorithm1(lidar, robot, fires, size_m, res, origin, caution, h_robot):
    n = int(round(size_m / res))
    ox, oy = origin
    height = np.full((n, n), -np.inf)
    col = np.floor((lidar[:, 0].astype(np.float64) - ox) / res).astype(int)
    row = np.floor((lidar[:, 1].astype(np.float64) - oy) / res).astype(int)
    inside = (col >= 0) & (col < n) & (row >= 0) & (row < n)
    np.maximum.at(height, (row[inside], col[inside]), lidar[inside, 2].astype(np.float32).astype(np.float64))
    rr, cc = np.mgrid[0:n, 0:n]
    cx, cy = ox + (cc + 0.5) * res, oy + (rr + 0.5) * res
    observed = np.isfinite(height)
    near = observed & ((cx - robot[0]) ** 2 + (cy - robot[1]) ** 2 <= 100.0)
    ground = float(np.percentile(height[near], 20))
    obstacle = observed & (height - ground > h_robot)
    q_danger = 2500.0 / max(0.1, caution)
    flux = np.zeros((n, n))
    inside_fire = np.zeros((n, n), bool)
    for f in fires:
        fr = int(np.floor((f["y_m"] - oy) / res))
        fc = int(np.floor((f["x_m"] - ox) / res))
        d = np.hypot(cx - f["x_m"], cy - f["y_m"])
        inside_fire |= d < f["radius_m"]
        q = f["power_w"] * CHI / (4 * np.pi * np.maximum(d, f["radius_m"]) ** 2)
        for r in range(n):
            for c in range(n):
                lr, lc = line(fr, fc, r, c)
                lr, lc = lr[1:-1], lc[1:-1]
                ok = (lr >= 0) & (lr < n) & (lc >= 0) & (lc < n)
                if not obstacle[lr[ok], lc[ok]].any():
                    flux[r, c] += q[r, c]
    occupancy = np.maximum(obstacle.astype(float), np.minimum(flux / q_danger, 1.0))
    occupancy[inside_fire] = 1.0
    return dict(height=height.astype(np.float32), obstacle=obstacle.astype(np.uint8),
                heat_flux=flux.astype(np.float32), occupancy=occupancy.astype(np.float32), ground=ground)


def plan_cost(occ, res, start_cell, goal_cell, beta):
    h, w = occ.shape
    cost = np.where(occ >= 1.0, np.inf, 1.0 + beta * occ.astype(np.float64))
    graph = lil_matrix((h * w, h * w))
    for r in range(h):
        for c in range(w):
            if not np.isfinite(cost[r, c]):
                continue
            for dr in (-1, 0, 1):
                for dc in (-1, 0, 1):
                    if (dr, dc) == (0, 0):
                        continue
                    r2, c2 = r + dr, c + dc
                    if not (0 <= r2 < h and 0 <= c2 < w) or not np.isfinite(cost[r2, c2]):
                        continue
                    if dr and dc and not (np.isfinite(cost[r + dr, c]) and np.isfinite(cost[r, c + dc])):
                        continue
                    length = res * (np.sqrt(2) if dr and dc else 1.0)
                    graph[r * w + c, r2 * w + c2] = length * cost[r2, c2]
    dist = dijkstra(graph.tocsr(), indices=start_cell[0] * w + start_cell[1])
    return float(dist[goal_cell[0] * w + goal_cell[1]])


def scene2(rng):
    """Two fires, walls, a map not centred on the origin at 0.15 m, caution 2, h_robot 0.3."""
    d = OUT / "scene2"
    d.mkdir(parents=True, exist_ok=True)
    size_m, res, origin = 15.0, 0.15, (-4.1, -9.35)
    pts = [np.column_stack([rng.uniform(-4.1, 10.9, 40000), rng.uniform(-9.35, 5.65, 40000), rng.normal(0.05, 0.02, 40000)])]
    for (x0, y0, x1, y1, top) in [(0.0, -2.0, 0.0, 2.5, 1.2), (3.0, -6.0, 8.0, -6.0, 0.6), (5.5, 1.0, 5.7, 4.0, 2.0)]:
        t = rng.uniform(0, 1, 3000)
        pts.append(np.column_stack([x0 + t * (x1 - x0) + rng.normal(0, 0.02, 3000), y0 + t * (y1 - y0) + rng.normal(0, 0.02, 3000), rng.uniform(0, top, 3000)]))
    pts.append(np.array([[50.0, 50.0, 3.0], [-30.0, 0.0, 1.0]]))  # outside the map
    lidar = np.concatenate(pts).astype(np.float32)
    write_ply(d / "lidar.ply", lidar)
    robot = (-2.5, -7.0)
    fires = [
        dict(x_m=2.2, y_m=0.4, radius_m=0.4, source="radius"),
        dict(x_m=7.3, y_m=-2.9, power_w=30000.0, source="power"),
    ]
    fires[0]["power_w"] = SIGMA * 2 * np.pi * 0.4**2 * T0**4 * GAMMA
    fires[1]["radius_m"] = float(np.sqrt(30000.0 / (SIGMA * T0**4 * GAMMA) / (2 * np.pi)))
    grids = algorithm1(lidar, robot, fires, size_m, res, origin, caution=2.0, h_robot=0.3)
    for name in ["height", "obstacle", "heat_flux", "occupancy"]:
        np.save(d / f"expected_{name}.npy", grids[name])
    goal = (10.0, 4.5)
    n = grids["occupancy"].shape[0]
    cell = lambda p: [int(np.floor((p[1] - origin[1]) / res)), int(np.floor((p[0] - origin[0]) / res))]
    cost = plan_cost(grids["occupancy"], res, cell(robot), cell(goal), beta=4.0)
    case = dict(size_m=size_m, resolution_m=res, origin=origin, robot=robot, goal=goal, caution=2.0, h_robot_m=0.3,
                beta=4.0, fires=fires, expected=dict(ground_height_m=grids["ground"], n_cells=n,
                n_obstacle_cells=int(grids["obstacle"].sum()), plan_cost=cost, start_cell=cell(robot), goal_cell=cell(goal)))
    (d / "case.json").write_text(json.dumps(case, indent=1))


def cloud3(rng):
    """Three hot blobs, a bridge of border points, outliers; DBSCAN eps 0.3, min_samples 4."""
    d = OUT / "cloud3"
    d.mkdir(parents=True, exist_ok=True)
    blobs = [rng.normal([0, 0, 0.4], 0.12, (150, 3)), rng.normal([2.0, 0.5, 0.3], 0.2, (80, 3)),
             rng.normal([0.9, 3.0, 0.5], 0.08, (40, 3))]
    bridge = np.column_stack([np.linspace(0.2, 1.8, 9), np.linspace(0.05, 0.45, 9), np.full(9, 0.35)])
    outliers = rng.uniform([-5, -5, 0], [5, 5, 2], (25, 3))
    cold = rng.uniform([-5, -5, 0], [5, 5, 2], (3000, 3))
    xyz = np.concatenate(blobs + [bridge, outliers, cold]).astype(np.float32)
    t = np.concatenate([rng.uniform(380, 470, 150 + 80 + 40 + 9 + 25), rng.uniform(280, 370, 3000)])
    t[rng.choice(len(t), 30, replace=False)] = np.nan  # points without a reading
    perm = rng.permutation(len(t))
    xyz, t = xyz[perm], t[perm].astype(np.float32)
    write_ply(d / "cloud.ply", xyz, t)
    hot = np.isfinite(t) & (t > 373.15)
    labels = np.full(len(t), -2, np.int32)
    labels[hot] = DBSCAN(eps=0.3, min_samples=4).fit(xyz[hot].astype(np.float64)).labels_
    np.save(d / "expected_labels.npy", labels)
    ids, counts = np.unique(labels[labels >= 0], return_counts=True)
    big = ids[np.argmax(counts)]
    case = dict(eps_m=0.3, min_samples=4, expected=dict(n_hot=int(hot.sum()), n_clusters=len(ids),
                n_noise=int((labels == -1).sum()), fire_n_points=int(counts.max()),
                fire=fire_from_cluster(xyz[labels == big].astype(np.float64))))
    (d / "case.json").write_text(json.dumps(case, indent=1))


def frame2(rng):
    """A depth PNG (mm) and a thermal PNG of decikelvin counts, plumb_bob with k3, a rotated mount."""
    d = OUT / "frame2"
    d.mkdir(parents=True, exist_ok=True)
    dw, dh, dfx, dfy, dcx, dcy = 96, 72, 80.0, 81.0, 47.3, 35.8
    tw, th = 80, 60
    K = [70.0, 0.0, 39.6, 0.0, 71.0, 29.1, 0.0, 0.0, 1.0]
    dist = [-0.21, 0.07, 0.0015, -0.001, -0.012]
    for name, (w, h, k, dd) in {"depth": (dw, dh, [dfx, 0, dcx, 0, dfy, dcy, 0, 0, 1], [0] * 5),
                                "thermal": (tw, th, K, dist)}.items():
        (d / f"{name}_info.yaml").write_text(
            f"image_width: {w}\nimage_height: {h}\ncamera_name: {name}\ncamera_matrix:\n  rows: 3\n  cols: 3\n"
            f"  data: {json.dumps([float(v) for v in k])}\ndistortion_model: plumb_bob\ndistortion_coefficients:\n"
            f"  rows: 1\n  cols: 5\n  data: {json.dumps([float(v) for v in dd])}\n")
    depth = rng.integers(400, 9000, (dh, dw)).astype(np.uint16)
    depth[rng.uniform(size=(dh, dw)) < 0.1] = 0
    write_png16(d / "depth.png", depth)
    counts = rng.integers(2800, 4700, (th, tw)).astype(np.uint16)
    counts[20:30, 30:45] = 4656  # a saturated hot patch (192.5 °C)
    write_png16(d / "thermal.png", counts)
    q = Rotation.from_euler("xyz", [0.03, -0.08, 0.02]).as_quat()  # x y z w
    t = [0.06, -0.02, 0.015]
    v, u = np.mgrid[0:dh, 0:dw]
    z = depth.astype(np.float64) / 1000.0
    pts = np.stack([(u - dcx) * z / dfx, (v - dcy) * z / dfy, z], axis=-1).reshape(-1, 3)
    pts = pts[depth.reshape(-1) > 0]
    p = pts @ Rotation.from_quat(q).as_matrix().T + np.array(t)
    x, y = p[:, 0] / p[:, 2], p[:, 1] / p[:, 2]
    k1, k2, p1, p2, k3 = dist
    r2 = x * x + y * y
    radial = 1 + k1 * r2 + k2 * r2**2 + k3 * r2**3
    xd = x * radial + 2 * p1 * x * y + p2 * (r2 + 2 * x * x)
    yd = y * radial + p1 * (r2 + 2 * y * y) + 2 * p2 * x * y
    col, row = np.rint(K[0] * xd + K[1] * yd + K[2]), np.rint(K[4] * yd + K[5])
    ok = (p[:, 2] > 0) & (col >= 0) & (col < tw) & (row >= 0) & (row < th)
    temp = np.full(len(pts), np.nan)
    temp[ok] = (counts[row[ok].astype(int), col[ok].astype(int)].astype(np.float64) * 0.1).astype(np.float32)
    np.save(d / "expected_temperature_k.npy", temp)
    case = dict(thermal_from_depth=dict(t=t, q_xyzw=[float(v) for v in q]), thermal_scale_k=0.1,
                expected=dict(n_points_in=dw * dh, n_invalid=int((depth == 0).sum()), n_with_temperature=int(ok.sum()),
                              n_hot=int((temp > 373.15).sum())))
    (d / "case.json").write_text(json.dumps(case, indent=1))


def grid4(rng):
    """A rectangular 45 × 70 occupancy grid with random hazards; the Dijkstra optimum."""
    d = OUT / "grid4"
    d.mkdir(parents=True, exist_ok=True)
    h, w, res = 45, 70, 0.25
    occ = rng.uniform(0, 0.6, (h, w)).astype(np.float32)
    occ[rng.uniform(size=(h, w)) < 0.18] = 1.0
    occ[5:40, 30] = 1.0
    occ[2, 2] = occ[42, 66] = 0.0
    np.save(d / "occupancy.npy", occ)
    origin = (3.0, -2.0)
    start, goal = (3.0 + 2.5 * res, -2.0 + 2.5 * res), (3.0 + 66.5 * res, -2.0 + 42.5 * res)
    cost = plan_cost(occ, res, (2, 2), (42, 66), beta=7.0)
    case = dict(resolution_m=res, origin=origin, start=start, goal=goal, beta=7.0, expected=dict(plan_cost=cost))
    (d / "case.json").write_text(json.dumps(case, indent=1))


if __name__ == "__main__":
    rng = np.random.default_rng(20261213)
    scene2(rng)
    cloud3(rng)
    frame2(rng)
    grid4(rng)
    print("wrote", OUT)
