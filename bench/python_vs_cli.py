"""Solve time from Python against the CLI's on one file (default M3500), interleaved runs, medians.

    target/venv/bin/python bench/python_vs_cli.py [FILE] [RUNS]

For each run: the CLI's `seconds_optimize` from `graphslam solve FILE --json`, and in one Python process
`problem.solve()`'s wall time (around the call, including the conversion of the result) and its
`seconds_optimize`. Reading is not timed on either side.
"""

import json
import pathlib
import statistics
import subprocess
import sys
import time

import graphslam

REPO = pathlib.Path(__file__).resolve().parents[1]
path = sys.argv[1] if len(sys.argv) > 1 else str(REPO.parent / "shared/datasets/g2o/M3500.g2o")
runs = int(sys.argv[2]) if len(sys.argv) > 2 else 15
cli = REPO / "target/release/graphslam"
problem = graphslam.read(path)
cli_s, py_wall, py_opt = [], [], []
for _ in range(runs):
    out = subprocess.run([cli, "solve", path, "--json"], capture_output=True, text=True, check=True)
    cli_s.append(json.loads(out.stdout)["seconds_optimize"])
    t = time.perf_counter()
    r = problem.solve()
    poses = r.poses
    py_wall.append(time.perf_counter() - t)
    py_opt.append(r.seconds_optimize)
m = statistics.median
print(f"{pathlib.Path(path).name}: {runs} runs, medians")
print(f"  CLI seconds_optimize      {m(cli_s):.4f} s")
print(f"  Python solve() wall time  {m(py_wall):.4f} s  ({m(py_wall) / m(cli_s):.3f}× the CLI)")
print(f"  Python seconds_optimize   {m(py_opt):.4f} s  ({m(py_opt) / m(cli_s):.3f}× the CLI)")
print(f"  chi2 {r.chi2:.6f}, {r.iterations} iterations, poses {poses.shape}")
