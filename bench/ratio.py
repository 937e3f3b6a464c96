#!/usr/bin/env python3
"""Join the JSON documents of the Open3D peer and of our pipeline and print side-by-side tables.

  ratio.py time OPEN3D_JSON OURS_JSON
      OPEN3D_JSON: `open3d_pipeline.py time --json` ({"tool": "open3d", "files": [{"file", "points",
                   "median_ms", "p90_ms", "clusters"}]})
      OURS_JSON:   `robot-agent bench --json` ({"tool": "cartomatic", "files": [{"file", "points",
                   "median_ms", "p90_ms", "objects"}]})
      Per file: both medians/p90s, cluster/object counts and ratio = open3d_median / ours_median
      (> 1: ours is faster); then the median (and geometric mean) of the per-file ratios.

  ratio.py mosd OPEN3D_JSON OURS_JSON [OURS_JSON...]
      Every document: {"segmentation": ..., "files": [{"file", "objects", "recovered", "best_iou": [..]}],
      "total_objects", "recovered"}. Per file: object count and recovered count of each tool
      (plus mean best IoU), then the totals.

Files are joined by path as given, then by real path, then by base name. Standard library only.
"""

import argparse
import json
import math
import os
import statistics
import sys


def load(path):
    try:
        with open(path) as f:
            text = f.read()
    except OSError as e:
        raise SystemExit(f"ratio.py: cannot read {path}: {e}")
    try:
        return json.loads(text)
    except json.JSONDecodeError as e:
        head = text[:300].replace("\n", "\\n")
        raise SystemExit(f"ratio.py: {path} is not one JSON document ({e}); starts with: {head!r}")


def keys(name):
    return (name, os.path.realpath(name), os.path.basename(name))


def index_files(doc, what):
    if not isinstance(doc, dict) or not isinstance(doc.get("files"), list):
        raise SystemExit(f"ratio.py: {what}: no 'files' list")
    by = {}
    for rec in doc["files"]:
        for k in keys(str(rec.get("file", ""))):
            by.setdefault(k, rec)
    return by


def lookup(by, name):
    for k in keys(name):
        if k in by:
            return by[k]
    return None


def fmt(v, spec):
    return "-" if v is None else format(v, spec)


def table(header, rows):
    cols = [header] + rows
    widths = [max(len(str(r[i])) for r in cols) for i in range(len(header))]
    def line(r):
        return "  ".join(str(c).ljust(w) if i == 0 else str(c).rjust(w) for i, (c, w) in enumerate(zip(r, widths)))
    print(line(header))
    print("  ".join("-" * w for w in widths))
    for r in rows:
        print(line(r))


def cmd_time(a):
    o3d_doc, ours_doc = load(a.open3d), load(a.ours)
    ours = index_files(ours_doc, a.ours)
    rows, ratios, missing = [], [], []
    for rec in o3d_doc.get("files", []):
        name = rec["file"]
        mine = lookup(ours, name)
        o_med, o_p90 = rec.get("median_ms"), rec.get("p90_ms")
        m_med = mine.get("median_ms") if mine else None
        m_p90 = mine.get("p90_ms") if mine else None
        ratio = o_med / m_med if (mine and o_med is not None and m_med) else None
        if ratio is not None:
            ratios.append(ratio)
        if mine is None:
            missing.append(name)
        rows.append([os.path.basename(name), fmt(rec.get("points"), "d"),
                     fmt(o_med, ".1f"), fmt(o_p90, ".1f"), fmt(rec.get("clusters"), "d"),
                     fmt(m_med, ".2f"), fmt(m_p90, ".2f"), fmt(mine.get("objects") if mine else None, "d"),
                     fmt(ratio, ".2f")])
    o3d_names = {k for r in o3d_doc.get("files", []) for k in keys(r["file"])}
    extra = [r["file"] for r in ours_doc["files"] if not any(k in o3d_names for k in keys(str(r.get("file"))))]
    print(f"open3d {o3d_doc.get('version', '?')} (threads {o3d_doc.get('threads', '?')}, open3d max threads "
          f"{o3d_doc.get('open3d_max_threads', '?')}, OMP_NUM_THREADS={o3d_doc.get('OMP_NUM_THREADS', '?')}, "
          f"repeat {o3d_doc.get('repeat', '?')}) vs {ours_doc.get('tool', 'ours')} "
          f"{ours_doc.get('version', '')}".rstrip())
    table(["file", "points", "o3d_med_ms", "o3d_p90_ms", "o3d_clusters",
           "ours_med_ms", "ours_p90_ms", "ours_objects", "ratio"], rows)
    for m in missing:
        print(f"warning: {m}: not in {a.ours}", file=sys.stderr)
    for m in extra:
        print(f"warning: {m}: only in {a.ours}", file=sys.stderr)
    if ratios:
        gmean = math.exp(sum(math.log(r) for r in ratios) / len(ratios))
        print(f"ratio = open3d_median / ours_median (> 1: ours faster); over {len(ratios)} files: "
              f"median {statistics.median(ratios):.2f}, geometric mean {gmean:.2f}, "
              f"min {min(ratios):.2f}, max {max(ratios):.2f}")
    else:
        print("no file present in both documents: no ratio", file=sys.stderr)
        return 1
    return 0


def label_of(doc, path):
    return str(doc.get("segmentation") or doc.get("tool") or os.path.basename(path))


def cmd_mosd(a):
    paths = [a.open3d] + a.ours
    docs = [load(p) for p in paths]
    labels = []
    for i, (d, p) in enumerate(zip(docs, paths)):
        lab = label_of(d, p)
        labels.append(lab if i > 0 or lab.startswith("open3d") else f"open3d:{lab}")
    idx = [index_files(d, p) for d, p in zip(docs, paths)]
    rows, mismatch = [], []
    for rec in docs[0]["files"]:
        name = rec["file"]
        row = [os.path.basename(name), fmt(rec.get("objects"), "d")]
        for j, by in enumerate(idx):
            r = lookup(by, name)
            if r is None:
                row += ["-", "-"]
                continue
            if r.get("objects") != rec.get("objects"):
                mismatch.append((name, labels[j], r.get("objects"), rec.get("objects")))
            ious = r.get("best_iou") or []
            row += [fmt(r.get("recovered"), "d"), fmt(sum(ious) / len(ious) if ious else None, ".3f")]
        rows.append(row)
    header = ["file", "objects"]
    for lab in labels:
        header += [f"{lab} rec", f"{lab} mIoU"]
    table(header, rows)
    print("totals (recovered/objects): " + ", ".join(
        f"{lab} {d.get('recovered', '-')}/{d.get('total_objects', '-')}" for lab, d in zip(labels, docs)))
    ths = {d.get("params", {}).get("iou") for d in docs if isinstance(d.get("params"), dict)}
    if ths - {None}:
        print(f"(recovered = best IoU >= {', '.join(str(t) for t in sorted(ths - {None}))}; mIoU = mean best IoU over the file's objects)")
    for name, lab, got, want in mismatch:
        print(f"warning: {os.path.basename(name)}: {lab} counts {got} objects, open3d {want}", file=sys.stderr)
    return 0


def main():
    p = argparse.ArgumentParser(prog="ratio.py", description=__doc__.split("\n")[0],
                                formatter_class=argparse.RawDescriptionHelpFormatter, epilog=__doc__)
    sub = p.add_subparsers(dest="cmd", required=True)
    t = sub.add_parser("time", help="timing table and open3d/ours ratio")
    t.add_argument("open3d", help="JSON of open3d_pipeline.py time --json")
    t.add_argument("ours", help="JSON of robot-agent bench --json")
    m = sub.add_parser("mosd", help="side-by-side mOSD segmentation table")
    m.add_argument("open3d", help="JSON of open3d_pipeline.py mosd --json")
    m.add_argument("ours", nargs="+", help="JSON(s) of robot-agent eval-seg --json")
    a = p.parse_args()
    return cmd_time(a) if a.cmd == "time" else cmd_mosd(a)


if __name__ == "__main__":
    try:
        sys.exit(main())
    except BrokenPipeError:  # e.g. `... | head`
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        sys.exit(1)
