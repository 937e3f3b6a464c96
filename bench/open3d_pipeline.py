#!/usr/bin/env python3
"""Open3D peer of the cartomatic perception pipeline (timing and segmentation quality).

Subcommands
-----------
time FILES... [--repeat N] [--threads N] [--json]
    Per frame (loading excluded from the timing): drop non-finite points; RANSAC plane
    (segment_plane(distance_threshold=0.02, ransac_n=3, num_iterations=1000)); remove the
    plane inliers and every point beneath the plane (normal oriented towards the camera origin,
    "beneath" = signed distance < 0); DBSCAN (cluster_dbscan(eps=0.01, min_points=10)); then for
    each cluster with >= 50 points the features: PCA (numpy SVD of the centred points) ->
    extents along the principal axes (3) and standard deviations (3); HSV colour (vectorised
    numpy) in cartesian form (S cos H, S sin H, V) -> mean (3) and variance (3).
    Reports the median and p90 wall-clock ms over --repeat runs and the number of clusters.

mosd FILES... [--eps 0.01] [--min-points 10] [--iou 0.7] [--json]
    Segmentation quality on labelled mOSD frames (PCD `label` field, parsed here in pure
    Python because Open3D drops unknown fields): the same plane removal + DBSCAN on the finite
    points, then for every ground-truth object (label >= 20, object id = label // 10) the best
    IoU with any DBSCAN cluster (IoU over the file's point indices; all DBSCAN clusters count,
    whatever their size), and the number of objects with best IoU >= --iou.

Reference check (mosd, the 12 files of ../shared/data/real/labeled_mosd, open3d 0.20.0,
1 thread, seed 0): the known reference is 23 of the 59 objects recovered at IoU >= 0.7, including
all 4 objects of learn0 (2) and test0 (2). This script reproduces it with its defaults
(eps 0.01, min_points 10): 23/59, learn0 2/2, test0 2/2. min_points 5, 20 and 30 also give 23/59,
so min_points 10 (the timing pipeline's setting) is kept. Caveat: the total depends on the RANSAC
plane by one object: one test60 object has best IoU 0.693 at seed 0, and seeds 1..4, or 2 threads
(--threads 0 on this 2-core machine), give 24/59 (that object crosses 0.7). Keep seed 0 and
1 thread to compare with the reference.

Threads
-------
Open3D 0.20 parallelises with oneAPI TBB (and some OpenMP), so OMP_NUM_THREADS alone does not bound
it: the script sets OMP_NUM_THREADS / OPENBLAS_NUM_THREADS / MKL_NUM_THREADS before importing
numpy and open3d AND calls open3d.utility.set_max_threads(N). Default N = 1 (the comparison with
our pipeline is per core); --threads N (or --threads 0 = no limit) to change it. The thread
limit actually in force is reported (text and JSON), together with the process CPU time per run
so that cpu_ms / wall_ms ~ 1 confirms a single-threaded run.

Reproducibility: open3d.utility.random.seed(0) is called before every run (every repetition
does the same RANSAC work, with 1 thread results are bit-identical between runs).
"""

import argparse
import os
import sys


def parse_args(argv=None):
    p = argparse.ArgumentParser(
        prog="open3d_pipeline.py",
        description="Open3D peer of the cartomatic perception pipeline: per-frame timing "
        "('time') and mOSD segmentation quality ('mosd').",
        formatter_class=argparse.RawDescriptionHelpFormatter,
        epilog="examples:\n"
        "  .venv-peers/bin/python bench/open3d_pipeline.py time ../shared/data/real/scenes/*.pcd\n"
        "  .venv-peers/bin/python bench/open3d_pipeline.py time --repeat 10 --json FILE.pcd\n"
        "  .venv-peers/bin/python bench/open3d_pipeline.py mosd ../shared/data/real/labeled_mosd/*.pcd\n",
    )
    common = argparse.ArgumentParser(add_help=False)
    common.add_argument("--threads", type=int, default=1,
                        help="thread limit for open3d/numpy (default 1: per-core comparison; 0 = no limit)")
    common.add_argument("--json", action="store_true", help="print one JSON document on stdout")
    common.add_argument("--seed", type=int, default=0, help="open3d random seed (default 0)")
    common.add_argument("--plane-threshold", type=float, default=0.02,
                        help="segment_plane distance_threshold in m (default 0.02)")
    common.add_argument("--ransac-iterations", type=int, default=1000,
                        help="segment_plane num_iterations (default 1000)")
    sub = p.add_subparsers(dest="cmd", required=True, metavar="{time,mosd}")

    t = sub.add_parser("time", parents=[common], help="time the whole pipeline per frame",
                       description="Time plane removal + DBSCAN + per-cluster features per frame.")
    t.add_argument("files", nargs="+", metavar="FILES", help="PCD files (any format open3d reads)")
    t.add_argument("--repeat", type=int, default=5, help="timed runs per file (default 5)")
    t.add_argument("--warmup", type=int, default=0, help="untimed runs per file before timing (default 0)")
    t.add_argument("--eps", type=float, default=0.01, help="DBSCAN eps in m (default 0.01)")
    t.add_argument("--min-points", type=int, default=10, help="DBSCAN min_points (default 10)")
    t.add_argument("--min-cluster", type=int, default=50,
                   help="clusters with fewer points get no features and are not counted (default 50)")

    m = sub.add_parser("mosd", parents=[common], help="segmentation quality on labelled mOSD frames",
                       description="Best IoU of each ground-truth mOSD object with the DBSCAN clusters.")
    m.add_argument("files", nargs="+", metavar="FILES", help="labelled mOSD PCD files (label x y z rgba)")
    m.add_argument("--eps", type=float, default=0.01, help="DBSCAN eps in m (default 0.01)")
    m.add_argument("--min-points", type=int, default=10, help="DBSCAN min_points (default 10)")
    m.add_argument("--iou", type=float, default=0.7, help="IoU needed to count an object as recovered (default 0.7)")
    return p.parse_args(argv)


ARGS = parse_args()

# Thread limits must be in the environment before numpy/open3d are imported.
if ARGS.threads > 0:
    for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
        os.environ[_var] = str(ARGS.threads)

import json  # noqa: E402
import math  # noqa: E402
import struct  # noqa: E402
import time  # noqa: E402

import numpy as np  # noqa: E402
import open3d as o3d  # noqa: E402

o3d.utility.set_verbosity_level(o3d.utility.VerbosityLevel.Error)
if ARGS.threads > 0:
    o3d.utility.set_max_threads(ARGS.threads)


def log(msg):
    print(msg, file=sys.stderr, flush=True)


def thread_info():
    return {
        "threads": ARGS.threads,
        "open3d_max_threads": o3d.utility.get_max_threads(),
        "OMP_NUM_THREADS": os.environ.get("OMP_NUM_THREADS"),
    }


# --------------------------------------------------------------------------------------------
# Pipeline stages (shared by both subcommands)
# --------------------------------------------------------------------------------------------

def remove_plane(pcd, threshold, iterations):
    """RANSAC dominant plane; returns (kept indices into pcd, plane [a,b,c,d] oriented to the origin, n_inliers)."""
    model, inliers = pcd.segment_plane(distance_threshold=threshold, ransac_n=3, num_iterations=iterations)
    a, b, c, d = (float(v) for v in model)
    # Orient the normal towards the camera origin: signed distance of (0,0,0) is d, make it positive.
    if d < 0:
        a, b, c, d = -a, -b, -c, -d
    norm = math.sqrt(a * a + b * b + c * c)
    a, b, c, d = a / norm, b / norm, c / norm, d / norm
    pts = np.asarray(pcd.points)
    signed = pts @ np.array([a, b, c]) + d
    keep = signed >= 0.0  # drop points beneath the plane ...
    keep[np.asarray(inliers, dtype=np.int64)] = False  # ... and the plane inliers
    return np.flatnonzero(keep), (a, b, c, d), len(inliers)


def rgb_to_hsv(rgb):
    """Vectorised RGB [0,1] (N,3) -> H in [0,1), S, V (each (N,))."""
    r, g, b = rgb[:, 0], rgb[:, 1], rgb[:, 2]
    maxc = rgb.max(axis=1)
    minc = rgb.min(axis=1)
    delta = maxc - minc
    v = maxc
    s = np.where(maxc > 0, delta / np.where(maxc > 0, maxc, 1.0), 0.0)
    safe = np.where(delta > 0, delta, 1.0)
    rc = (maxc - r) / safe
    gc = (maxc - g) / safe
    bc = (maxc - b) / safe
    h = np.where(maxc == r, bc - gc, np.where(maxc == g, 2.0 + rc - bc, 4.0 + gc - rc))
    h = np.where(delta > 0, (h / 6.0) % 1.0, 0.0)
    return h, s, v


def cluster_features(pts, rgb):
    """12-D global feature of one cluster: PCA extents (3), PCA std devs (3), HSV-cartesian mean (3), variance (3)."""
    centred = pts - pts.mean(axis=0)
    _, sing, vt = np.linalg.svd(centred, full_matrices=False)
    proj = centred @ vt.T
    extents = proj.max(axis=0) - proj.min(axis=0)
    stds = sing / math.sqrt(len(pts))  # = proj.std(axis=0) (population)
    h, s, v = rgb_to_hsv(rgb)
    ang = 2.0 * math.pi * h
    cart = np.stack((s * np.cos(ang), s * np.sin(ang), v), axis=1)
    return np.concatenate((extents, stds, cart.mean(axis=0), cart.var(axis=0)))


def run_frame(pcd, a):
    """The timed frame. `pcd` is a private copy (modified in place). Returns (clusters, features, info)."""
    pcd.remove_non_finite_points()
    n_finite = len(pcd.points)
    kept, plane, n_inl = remove_plane(pcd, a.plane_threshold, a.ransac_iterations)
    obj = pcd.select_by_index(kept)
    labels = np.asarray(obj.cluster_dbscan(eps=a.eps, min_points=a.min_points, print_progress=False))
    pts = np.asarray(obj.points)
    cols = np.asarray(obj.colors) if obj.has_colors() else np.zeros_like(pts)
    order = np.argsort(labels, kind="stable")
    sorted_labels = labels[order]
    n_noise = int(np.searchsorted(sorted_labels, 0))
    feats = []
    if len(sorted_labels) > n_noise:
        bounds = np.flatnonzero(np.diff(sorted_labels[n_noise:])) + 1 + n_noise
        for idx in np.split(order[n_noise:], bounds - n_noise):
            if len(idx) >= a.min_cluster:
                feats.append(cluster_features(pts[idx], cols[idx]))
    info = {"finite_points": n_finite, "plane_inliers": n_inl, "above_plane": int(len(kept)),
            "dbscan_clusters": int(labels.max() + 1) if len(labels) else 0, "plane": plane}
    return len(feats), feats, info


def percentile(values, q):
    return float(np.percentile(np.asarray(values, dtype=np.float64), q))  # linear interpolation


def cmd_time(a):
    results = []
    for path in a.files:
        src = o3d.io.read_point_cloud(path, remove_nan_points=False, remove_infinite_points=False)
        n_points = len(src.points)
        if n_points == 0:
            raise SystemExit(f"{path}: no points read")
        for _ in range(a.warmup):
            o3d.utility.random.seed(a.seed)
            run_frame(o3d.geometry.PointCloud(src), a)
        walls, cpus, clusters, info = [], [], None, None
        for _ in range(a.repeat):
            frame = o3d.geometry.PointCloud(src)  # copy excluded from timing
            o3d.utility.random.seed(a.seed)
            c0, t0 = time.process_time(), time.perf_counter()
            n_clusters, _, info = run_frame(frame, a)
            t1, c1 = time.perf_counter(), time.process_time()
            walls.append((t1 - t0) * 1e3)
            cpus.append((c1 - c0) * 1e3)
            if clusters is not None and clusters != n_clusters:
                log(f"warning: {path}: cluster count changed between runs ({clusters} -> {n_clusters})")
            clusters = n_clusters
        r = {"file": path, "points": n_points, "finite_points": info["finite_points"],
             "median_ms": round(percentile(walls, 50), 3), "p90_ms": round(percentile(walls, 90), 3),
             "clusters": clusters, "cpu_median_ms": round(percentile(cpus, 50), 3),
             "plane_inliers": info["plane_inliers"], "above_plane": info["above_plane"],
             "dbscan_clusters": info["dbscan_clusters"], "runs_ms": [round(w, 3) for w in walls]}
        results.append(r)
        if a.threads == 1 and r["median_ms"] > 1.1 * r["cpu_median_ms"]:
            log(f"warning: {os.path.basename(path)}: wall median {r['median_ms']:.0f} ms > 1.1 x CPU median "
                f"{r['cpu_median_ms']:.0f} ms with 1 thread: the machine is busy, timings are inflated")
        if not a.json:
            print(f"{os.path.basename(path)}: points {n_points} finite {r['finite_points']} "
                  f"inliers {r['plane_inliers']} above {r['above_plane']} | median {r['median_ms']:.1f} ms "
                  f"p90 {r['p90_ms']:.1f} ms (cpu {r['cpu_median_ms']:.1f} ms) | clusters>={a.min_cluster}: "
                  f"{clusters} (dbscan {r['dbscan_clusters']})", flush=True)
    ti = thread_info()
    if a.json:
        doc = {"tool": "open3d", "version": o3d.__version__, "numpy": np.__version__, **ti,
               "repeat": a.repeat,
               "params": {"plane_threshold": a.plane_threshold, "ransac_n": 3,
                          "ransac_iterations": a.ransac_iterations, "eps": a.eps, "min_points": a.min_points,
                          "min_cluster": a.min_cluster, "seed": a.seed},
               "files": results}
        print(json.dumps(doc, indent=2))
    else:
        print(f"open3d {o3d.__version__}, threads {ti['threads']} (open3d max threads "
              f"{ti['open3d_max_threads']}, OMP_NUM_THREADS={ti['OMP_NUM_THREADS']}), repeat {a.repeat}")


# --------------------------------------------------------------------------------------------
# PCD reader with labels (pure Python LZF, binary_compressed structure-of-arrays layout)
# --------------------------------------------------------------------------------------------

def lzf_decompress(data, out_len):
    """LZF (liblzf lzf_d.c) decompression in pure Python."""
    out = bytearray(out_len)
    ip, op, n = 0, 0, len(data)
    while ip < n:
        ctrl = data[ip]
        ip += 1
        if ctrl < 32:  # literal run of ctrl + 1 bytes
            ln = ctrl + 1
            if op + ln > out_len or ip + ln > n:
                raise ValueError("LZF: literal run out of bounds")
            out[op:op + ln] = data[ip:ip + ln]
            ip += ln
            op += ln
        else:  # back reference
            ln = ctrl >> 5
            if ln == 7:
                ln += data[ip]
                ip += 1
            ref = op - ((ctrl & 0x1F) << 8) - data[ip] - 1
            ip += 1
            ln += 2
            if ref < 0 or op + ln > out_len:
                raise ValueError("LZF: back reference out of bounds")
            if op - ref >= ln:  # no overlap
                out[op:op + ln] = out[ref:ref + ln]
            else:  # overlapping copy: repeat the period
                for k in range(ln):
                    out[op + k] = out[ref + k]
            op += ln
    if op != out_len:
        raise ValueError(f"LZF: decompressed {op} bytes, expected {out_len}")
    return bytes(out)


_PCD_TYPES = {("F", 4): "<f4", ("F", 8): "<f8", ("U", 1): "<u1", ("U", 2): "<u2", ("U", 4): "<u4",
              ("U", 8): "<u8", ("I", 1): "<i1", ("I", 2): "<i2", ("I", 4): "<i4", ("I", 8): "<i8"}


def read_pcd_fields(path):
    """Read a PCD file into {field: ndarray (points,) or (points, count)} plus the header dict.

    Supports DATA ascii, binary (array of structures) and binary_compressed (LZF over a
    structure-of-arrays block: all values of field 0, then all of field 1, ...). Point order is
    the file's order.
    """
    with open(path, "rb") as f:
        raw = f.read()
    header, pos = {}, 0
    while True:
        end = raw.index(b"\n", pos)
        line = raw[pos:end].decode("ascii", "replace").strip()
        pos = end + 1
        if not line or line.startswith("#"):
            continue
        key, _, rest = line.partition(" ")
        header[key.upper()] = rest.split()
        if key.upper() == "DATA":
            break
    fields = header["FIELDS"]
    sizes = [int(s) for s in header["SIZE"]]
    types = header["TYPE"]
    counts = [int(c) for c in header.get("COUNT", ["1"] * len(fields))]
    width, height = int(header["WIDTH"][0]), int(header.get("HEIGHT", ["1"])[0])
    npts = int(header.get("POINTS", [width * height])[0])
    dtypes = [np.dtype(_PCD_TYPES[(t, s)]) for t, s in zip(types, sizes)]
    kind = header["DATA"][0].lower()
    out = {}
    if kind == "binary_compressed":
        csize, usize = struct.unpack_from("<II", raw, pos)
        buf = lzf_decompress(raw[pos + 8:pos + 8 + csize], usize)
        off = 0
        for name, dt, cnt in zip(fields, dtypes, counts):
            nbytes = dt.itemsize * cnt * npts
            arr = np.frombuffer(buf, dtype=dt, count=cnt * npts, offset=off)
            out[name] = arr if cnt == 1 else arr.reshape(npts, cnt)
            off += nbytes
        if off != usize:
            raise ValueError(f"{path}: binary_compressed size mismatch ({off} != {usize})")
    elif kind == "binary":
        rec = np.dtype([(f"{n}_{i}", dt, (c,)) for i, (n, dt, c) in enumerate(zip(fields, dtypes, counts))])
        arr = np.frombuffer(raw, dtype=rec, count=npts, offset=pos)
        for i, (n, c) in enumerate(zip(fields, counts)):
            col = arr[f"{n}_{i}"]
            out[n] = col[:, 0] if c == 1 else col
    elif kind == "ascii":
        vals = np.array(raw[pos:].split(), dtype=object).reshape(npts, sum(counts))
        col = 0
        for n, dt, c in zip(fields, dtypes, counts):
            block = vals[:, col:col + c].astype(np.float64 if dt.kind == "f" else np.int64).astype(dt)
            out[n] = block[:, 0] if c == 1 else block
            col += c
    else:
        raise ValueError(f"{path}: unsupported DATA {kind}")
    return out, {"width": width, "height": height, "points": npts, "data": kind}


def segment_labels(xyz, a):
    """Plane removal + DBSCAN on the finite points of xyz (N,3); returns per-file-index cluster id (-1 = none)."""
    finite_idx = np.flatnonzero(np.isfinite(xyz).all(axis=1))
    pcd = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(xyz[finite_idx].astype(np.float64)))
    o3d.utility.random.seed(a.seed)
    kept, plane, n_inl = remove_plane(pcd, a.plane_threshold, a.ransac_iterations)
    obj = pcd.select_by_index(kept)
    labels = np.asarray(obj.cluster_dbscan(eps=a.eps, min_points=a.min_points, print_progress=False))
    per_point = np.full(len(xyz), -1, dtype=np.int64)
    per_point[finite_idx[kept]] = labels
    return per_point, {"finite_points": int(len(finite_idx)), "plane_inliers": n_inl, "above_plane": int(len(kept)),
                       "dbscan_clusters": int(labels.max() + 1) if len(labels) else 0, "plane": plane}


def best_ious(gt_labels, clusters):
    """For each object id (label >= 20 -> label // 10), the best IoU with any cluster id >= 0."""
    gt_labels = gt_labels.astype(np.int64)
    obj_ids = np.where(gt_labels >= 20, gt_labels // 10, -1)
    n_clusters = int(clusters.max() + 1) if len(clusters) else 0
    cluster_size = np.bincount(clusters[clusters >= 0], minlength=n_clusters)
    res = []
    for oid in np.unique(obj_ids[obj_ids >= 0]):
        members = obj_ids == oid
        size = int(members.sum())
        hit = clusters[members]
        hit = hit[hit >= 0]
        best, best_c = 0.0, -1
        if len(hit):
            inter = np.bincount(hit, minlength=n_clusters)
            cand = np.flatnonzero(inter)
            iou = inter[cand] / (size + cluster_size[cand] - inter[cand])
            k = int(np.argmax(iou))
            best, best_c = float(iou[k]), int(cand[k])
        res.append({"object": int(oid), "points": size, "best_iou": best, "cluster": best_c})
    return res


def cmd_mosd(a):
    files, tot_obj, tot_rec = [], 0, 0
    for path in a.files:
        data, hdr = read_pcd_fields(path)
        for need in ("label", "x", "y", "z"):
            if need not in data:
                raise SystemExit(f"{path}: no '{need}' field")
        xyz = np.stack((data["x"], data["y"], data["z"]), axis=1)
        clusters, info = segment_labels(xyz, a)
        objs = best_ious(data["label"], clusters)
        ious = [o["best_iou"] for o in objs]
        rec = sum(1 for v in ious if v >= a.iou)
        tot_obj += len(objs)
        tot_rec += rec
        files.append({"file": path, "objects": len(objs), "recovered": rec,
                      "best_iou": [round(v, 4) for v in ious],
                      "object_points": [o["points"] for o in objs], "points": hdr["points"],
                      "finite_points": info["finite_points"], "plane_inliers": info["plane_inliers"],
                      "above_plane": info["above_plane"], "dbscan_clusters": info["dbscan_clusters"]})
        if not a.json:
            print(f"{os.path.basename(path)}: objects {len(objs)} recovered {rec} best IoU "
                  f"[{', '.join(f'{v:.3f}' for v in ious)}] (dbscan clusters {info['dbscan_clusters']})",
                  flush=True)
    ti = thread_info()
    if a.json:
        doc = {"tool": "open3d", "version": o3d.__version__, "segmentation": "open3d-dbscan", **ti,
               "params": {"plane_threshold": a.plane_threshold, "ransac_n": 3,
                          "ransac_iterations": a.ransac_iterations, "eps": a.eps,
                          "min_points": a.min_points, "iou": a.iou, "seed": a.seed},
               "files": files, "total_objects": tot_obj, "recovered": tot_rec}
        print(json.dumps(doc, indent=2))
    else:
        print(f"total: recovered {tot_rec} of {tot_obj} objects at IoU >= {a.iou} "
              f"(open3d {o3d.__version__}, DBSCAN eps {a.eps} min_points {a.min_points}, threads {ti['threads']})")


def main():
    try:
        if ARGS.cmd == "time":
            if ARGS.repeat < 1:
                raise SystemExit("--repeat must be >= 1")
            cmd_time(ARGS)
        else:
            cmd_mosd(ARGS)
    except BrokenPipeError:  # e.g. `... | head`
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        sys.exit(1)


if __name__ == "__main__":
    main()
