#!/usr/bin/env python3
"""A pose-graph chain of N EDGE_SE2 lines without vertex lines: the file docs/BENCHMARKS.md ("Memory")
measures peak memory per factor on. Odometry of 1 m forward, 0.01 rad left, with small Gaussian noise
(seed 1); information diag(100, 100, 1000).

usage: bench/chain.py N > chain.g2o
"""
import random
import sys

n = int(sys.argv[1])
rnd = random.Random(1)
out = sys.stdout
for i in range(n):
    dx = 1 + rnd.gauss(0, 0.01)
    dy = rnd.gauss(0, 0.01)
    dt = 0.01 + rnd.gauss(0, 0.001)
    out.write(f"EDGE_SE2 {i} {i + 1} {dx:.6f} {dy:.6f} {dt:.6f} 100 0 0 100 0 1000\n")
