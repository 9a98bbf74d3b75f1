#!/usr/bin/env python3
"""GTSAM 4.3 Levenberg-Marquardt on a 2D g2o pose graph, timed in-process.

The file is read with `gtsam.readG2o(path, is3D=False)`. That reader keeps VERTEX_SE2 and EDGE_SE2 only: it
does not read landmark edges (EDGE_SE2_XY), so files with landmarks are refused here rather than solved as a
different problem. The gauge is removed as GTSAM's own examples do, with a tight prior on the first pose
(sigmas 1e-6 m, 1e-6 m, 1e-8 rad). LM runs with at most 100 iterations and relative error tolerance 1e-6
(GTSAM's other defaults).

Timing: constructing the optimizer (where GTSAM computes its fill-reducing ordering, once, and the initial
error) plus `optimize()`; reading the file and building the factor graph are excluded.
chi2 (chi2_initial, chi2_final) is the quantity g2o and graphslam report, sum of e^T Omega e over the file's
edges with g2o's residual e = t2v(Z^-1 Xi^-1 Xj) (translation as is, angle wrapped), evaluated here on GTSAM's
estimates. GTSAM itself minimizes a slightly different error: its BetweenFactor<Pose2> residual is the SE(2)
logarithm Logmap(Z^-1 Xi^-1 Xj), whose translation part differs from t2v's when the rotation error is large.
2 x GTSAM's own error of the file's edges (prior excluded) is printed as chi2_*_gtsam.

usage: gtsam_lm.py FILE
prints one JSON line: dataset, tool, chi2_initial, chi2_final, iterations, seconds_optimize (+ sizes).
"""
import json
import os
import sys
import time

import gtsam
import numpy as np


def chi2_g2o(graph, values):
    """Sum of e^T Omega e with g2o's EDGE_SE2 residual, over the BetweenFactorPose2 factors of `graph`."""
    total = 0.0
    for k in range(graph.size()):
        factor = graph.at(k)
        a, b = factor.keys()
        d = factor.measured().between(values.atPose2(a).between(values.atPose2(b)))
        e = np.array([d.x(), d.y(), np.arctan2(np.sin(d.theta()), np.cos(d.theta()))])
        r = factor.noiseModel().R()
        w = r @ e
        total += float(w @ w)
    return total


def main():
    if len(sys.argv) < 2:
        sys.exit(__doc__)
    path = sys.argv[1]

    with open(path) as f:
        if any(line.startswith("EDGE_SE2_XY") for line in f):
            sys.exit(f"{path}: landmark edges (EDGE_SE2_XY), which gtsam.readG2o does not read")

    graph, initial = gtsam.readG2o(path, False)
    edges = graph.size()
    anchored = gtsam.NonlinearFactorGraph(graph)
    first = min(initial.keys())
    prior_noise = gtsam.noiseModel.Diagonal.Sigmas([1e-6, 1e-6, 1e-8])
    anchored.add(gtsam.PriorFactorPose2(first, initial.atPose2(first), prior_noise))

    params = gtsam.LevenbergMarquardtParams()
    params.setMaxIterations(100)
    params.setRelativeErrorTol(1e-6)
    t0 = time.perf_counter()
    optimizer = gtsam.LevenbergMarquardtOptimizer(anchored, initial, params)
    result = optimizer.optimize()
    seconds = time.perf_counter() - t0

    print(json.dumps({
        "dataset": os.path.basename(path),
        "tool": "gtsam",
        "algorithm": "levenberg-marquardt",
        "poses": initial.size(),
        "landmarks": 0,
        "edges": edges,
        "chi2_initial": chi2_g2o(graph, initial),
        "chi2_final": chi2_g2o(graph, result),
        "chi2_initial_gtsam": 2.0 * graph.error(initial),
        "chi2_final_gtsam": 2.0 * graph.error(result),
        "iterations": optimizer.iterations(),
        "seconds_optimize": seconds,
    }))


if __name__ == "__main__":
    main()
