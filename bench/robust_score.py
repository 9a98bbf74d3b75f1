#!/usr/bin/env python3
"""Score `graphslam solve CORRUPTED --robust MODE` against the clean solve (no third-party modules).

For each corrupted file (written by `graphslam corrupt`, with its `.outliers.json` sidecar):
  ATE     of the robust estimate against the clean file's solved poses, after the best rigid 2D alignment;
  false   share of the planted false factors rejected (final weight < 0.1);
  true    how many of the file's other outlier-prone factors were rejected;
  time    median optimize time over RUNS runs, interleaved with the clean file's solve, and the ratio. The
          clean solve starts from the file's estimate (`--init file`), as the robust one does: the default
          `--init auto` would start it chordal, whose relaxation is not counted in `seconds_optimize`.

usage: bench/robust_score.py [--bin PATH] [--mode auto] [--runs 3] CLEAN.g2o CORRUPTED.g2o [...]
The clean file is solved once with default options to give the reference poses.
"""
import argparse
import json
import math
import os
import statistics
import subprocess
import sys
import tempfile


def poses(path):
    out = {}
    with open(path) as f:
        for line in f:
            t = line.split()
            if t and t[0] == "VERTEX_SE2":
                out[int(t[1])] = (float(t[2]), float(t[3]))
    return out


def ate(est, ref):
    """RMSE of positions after the rigid (rotation + translation) alignment of est onto ref."""
    ids = sorted(set(est) & set(ref))
    n = len(ids)
    ax = sum(est[i][0] for i in ids) / n
    ay = sum(est[i][1] for i in ids) / n
    bx = sum(ref[i][0] for i in ids) / n
    by = sum(ref[i][1] for i in ids) / n
    sxx = sxy = 0.0
    for i in ids:
        px, py = est[i][0] - ax, est[i][1] - ay
        qx, qy = ref[i][0] - bx, ref[i][1] - by
        sxx += px * qx + py * qy
        sxy += px * qy - py * qx
    th = math.atan2(sxy, sxx)
    c, s = math.cos(th), math.sin(th)
    se = 0.0
    for i in ids:
        px, py = est[i][0] - ax, est[i][1] - ay
        qx, qy = ref[i][0] - bx, ref[i][1] - by
        se += (c * px - s * py - qx) ** 2 + (s * px + c * py - qy) ** 2
    return math.sqrt(se / n)


def solve(binary, path, extra, out=None):
    cmd = [binary, "solve", path, "--json"] + extra
    if out:
        cmd += ["-o", out, "--force"]
    r = subprocess.run(cmd, capture_output=True, text=True)
    if r.returncode != 0:
        raise SystemExit(f"{' '.join(cmd)}: {r.stderr.strip()}")
    return json.loads(r.stdout)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--bin", default=os.path.join(os.path.dirname(__file__), "../target/release/graphslam"))
    ap.add_argument("--mode", default="auto")
    ap.add_argument("--runs", type=int, default=3)
    ap.add_argument("clean")
    ap.add_argument("corrupted", nargs="+")
    a = ap.parse_args()
    tmp = tempfile.mkdtemp()
    ref_path = os.path.join(tmp, "clean.g2o")
    # The reference is the default solve (`--init auto`): from the file's start a long Manhattan world's
    # composed odometry stops in a local minimum, which would make every robust answer look wrong.
    clean = solve(a.bin, a.clean, [], ref_path)
    ref = poses(ref_path)
    print(f"clean {os.path.basename(a.clean)}: chi2 {clean['chi2_final']:.6f}")
    print("| file | ATE vs clean | false rejected | true rejected | chi2 | time s | time / clean |")
    print("|---|---|---|---|---|---|---|")
    for path in a.corrupted:
        with open(path + ".outliers.json") as f:
            planted = {o["factor"] for o in json.load(f)["false_factors"]}
        est_path = os.path.join(tmp, "est.g2o")
        times, clean_times = [], []
        for run in range(a.runs):
            j = solve(a.bin, path, ["--robust", a.mode], est_path if run == 0 else None)
            times.append(j["seconds_optimize"])
            if run == 0:
                first = j
            clean_times.append(solve(a.bin, a.clean, ["--init", "file"])["seconds_optimize"])
        rejected = {o["factor"] for o in (first.get("outliers") or {}).get("factors", []) if o["rejected"]}
        t, tc = statistics.median(times), statistics.median(clean_times)
        print(
            f"| {os.path.basename(path)} | {ate(poses(est_path), ref):.3f} m | "
            f"{100 * len(rejected & planted) / max(1, len(planted)):.2f} % | {len(rejected - planted)} | "
            f"{first['chi2_final']:.6f} | {t:.3f} | {t / tc:.2f} |",
            flush=True,
        )


if __name__ == "__main__":
    sys.exit(main())
