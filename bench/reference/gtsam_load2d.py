#!/usr/bin/env python3
"""GTSAM's own reading of a TORO/GTSAM-text file (`gtsam.load2D`, its default noise format: the zero-pattern
guess), then GTSAM LM from the loader's initial estimate (odometry composed in file order), timed in-process.

Beside graphslam's `solve FILE --noise-format auto`: prints the noise model of the first edge as GTSAM built
it (sigmas), the g2o-style chi2 (sum of e^T Omega e with g2o's residual, as graphslam reports it) at the
start and the end, and 2 x GTSAM's own error. Prior on the first pose as in gtsam_lm.py; at most
--iterations LM iterations (default 100), relative error tolerance 1e-6.

usage: gtsam_load2d.py FILE [--iterations N]
"""
import json
import sys
import time

import gtsam

from gtsam_lm import chi2_g2o


def main():
    args = sys.argv[1:]
    if not args:
        sys.exit(__doc__)
    path = args[0]
    iterations = int(args[args.index("--iterations") + 1]) if "--iterations" in args else 100
    graph, initial = gtsam.load2D(path)
    first_noise = graph.at(0).noiseModel()
    anchored = gtsam.NonlinearFactorGraph(graph)
    first = min(initial.keys())
    anchored.add(
        gtsam.PriorFactorPose2(first, initial.atPose2(first), gtsam.noiseModel.Diagonal.Sigmas([1e-6, 1e-6, 1e-8]))
    )
    params = gtsam.LevenbergMarquardtParams()
    params.setMaxIterations(iterations)
    params.setRelativeErrorTol(1e-6)
    t = time.perf_counter()
    opt = gtsam.LevenbergMarquardtOptimizer(anchored, initial, params)
    result = opt.optimize()
    seconds = time.perf_counter() - t
    print(
        json.dumps(
            {
                "dataset": path,
                "tool": "gtsam-load2D",
                "poses": initial.size(),
                "edges": graph.size(),
                "first_edge_sigmas": [float(s) for s in first_noise.sigmas()],
                "chi2_initial": chi2_g2o(graph, initial),
                "chi2_final": chi2_g2o(graph, result),
                "chi2_initial_gtsam": 2 * graph.error(initial),
                "chi2_final_gtsam": 2 * graph.error(result),
                "iterations": opt.iterations(),
                "seconds_optimize": seconds,
            }
        )
    )


if __name__ == "__main__":
    main()
