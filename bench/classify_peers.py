#!/usr/bin/env python3
"""scikit-learn peers of the classifier benchmarks (issue #4): SVC (RBF kernel, the thesis's
sigma = 1, i.e. gamma = 1 / (2 sigma^2) = 0.5, and gamma="scale") and 1-nearest-neighbour, on the
same CSVs as `robot-agent bench-classify`, after a StandardScaler fitted on the training set.

  classify_peers.py [--train data/sim-db/train.csv] [--test data/sim-db/test.csv] [--passes N] [--json]

Per classifier: the accuracy, and the prediction time per object measured two ways, the median
of N passes each: `batch` (one predict call on the whole test set, divided by its size: the
library's best case) and `single` (one predict call per object, as a robot classifies objects one
at a time). Feature columns are every column but `label` and the database's bookkeeping columns.
"""

import argparse
import json
import re
import statistics
import time

import numpy as np
from sklearn.neighbors import KNeighborsClassifier
from sklearn.preprocessing import StandardScaler
from sklearn.svm import SVC

METADATA = {"seed", "object", "view", "distance_m", "purity", "split"}
SPLIT = re.compile(r"^l\d+p\d+_")


def load(path):
    with open(path) as f:
        header = f.readline().strip().split(",")
    rows = np.genfromtxt(path, delimiter=",", dtype=str, skip_header=1)
    label_col = header.index("label")
    # Whole-object features only: split-level columns are named l{L}p{P}_<feature>.
    feats = [i for i, n in enumerate(header) if i != label_col and n not in METADATA and not SPLIT.match(n)]
    x = rows[:, feats].astype(float)
    y = rows[:, label_col]
    return x, y


def timed(fn, passes):
    samples = []
    for _ in range(passes):
        t = time.perf_counter()
        fn()
        samples.append(time.perf_counter() - t)
    return statistics.median(samples)


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--train", default="data/sim-db/train.csv")
    ap.add_argument("--test", default="data/sim-db/test.csv")
    ap.add_argument("--passes", type=int, default=20)
    ap.add_argument("--json", action="store_true")
    a = ap.parse_args()
    xtr, ytr = load(a.train)
    xte, yte = load(a.test)
    scaler = StandardScaler().fit(xtr)
    xtr, xte = scaler.transform(xtr), scaler.transform(xte)
    peers = [
        ("sklearn SVC sigma=1", SVC(kernel="rbf", C=1.0, gamma=0.5)),
        ("sklearn SVC gamma=scale", SVC(kernel="rbf", C=1.0, gamma="scale")),
        ("sklearn 1-NN", KNeighborsClassifier(n_neighbors=1)),
    ]
    out = []
    n = len(yte)
    for name, clf in peers:
        clf.fit(xtr, ytr)
        acc = float((clf.predict(xte) == yte).mean())
        batch = timed(lambda: clf.predict(xte), a.passes) / n
        single_passes = max(1, a.passes // 10)
        single = timed(lambda: [clf.predict(xte[i : i + 1]) for i in range(n)], single_passes) / n
        out.append({"classifier": name, "accuracy": acc, "batch_ns_per_object": batch * 1e9, "single_ns_per_object": single * 1e9})
    doc = {"tool": "scikit-learn", "test_objects": n, "predict": out}
    if a.json:
        print(json.dumps(doc))
    else:
        for r in out:
            print(f"{r['classifier']:26} accuracy {100 * r['accuracy']:6.2f} %  batch {r['batch_ns_per_object'] / 1e3:8.3f} µs/object  single {r['single_ns_per_object'] / 1e3:8.1f} µs/object")


if __name__ == "__main__":
    main()
