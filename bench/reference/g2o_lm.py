#!/usr/bin/env python3
"""g2o (g2opy 2.3, the official Python bindings) Levenberg-Marquardt on a 2D g2o file, timed in-process.

Mirrors what the g2o command-line tool does with `-solver lm_var`: the file is read by g2o's own loader
(VERTEX_SE2, VERTEX_XY, EDGE_SE2, EDGE_SE2_XY, ...), the gauge is removed by fixing one pose (here: the pose
with the smallest id), and the Levenberg-Marquardt algorithm runs over a variable-size block solver with the
Eigen sparse Cholesky linear solver. g2o has no convergence test of its own: it iterates until the iteration
limit or until LM finds no step that lowers chi2 (10 rejected trials), which is what ends a converged run.

Timing: only `optimize()` (loading, graph building and the initial chi2 are excluded).
chi2 is g2o's active chi2, sum of e^T Omega e over all edges.

usage: g2o_lm.py FILE [max_iterations=100]
prints one JSON line: dataset, tool, chi2_initial, chi2_final, iterations, seconds_optimize (+ sizes).
"""
import json
import os
import sys
import time

import g2opy as g2o


def main():
    if len(sys.argv) < 2:
        sys.exit(__doc__)
    path = sys.argv[1]
    max_iterations = int(sys.argv[2]) if len(sys.argv) > 2 else 100

    opt = g2o.SparseOptimizer()
    linear = g2o.LinearSolverEigenX()
    opt.set_algorithm(g2o.OptimizationAlgorithmLevenberg(g2o.BlockSolverX(linear)))
    if not opt.load(path):
        sys.exit(f"g2o could not load {path}")

    vertices = opt.vertices()
    poses = [i for i, v in vertices.items() if isinstance(v, g2o.VertexSE2)]
    if not poses:
        sys.exit(f"{path}: no VERTEX_SE2")
    vertices[min(poses)].set_fixed(True)

    opt.initialize_optimization()
    opt.compute_active_errors()
    chi2_initial = opt.active_chi2()

    t0 = time.perf_counter()
    iterations = opt.optimize(max_iterations)
    seconds = time.perf_counter() - t0

    opt.compute_active_errors()
    print(json.dumps({
        "dataset": os.path.basename(path),
        "tool": "g2o",
        "algorithm": "levenberg-marquardt",
        "poses": len(poses),
        "landmarks": len(vertices) - len(poses),
        "edges": len(opt.edges()),
        "chi2_initial": chi2_initial,
        "chi2_final": opt.active_chi2(),
        "iterations": iterations,
        "seconds_optimize": seconds,
    }))


if __name__ == "__main__":
    main()
