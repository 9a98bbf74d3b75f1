#!/usr/bin/env python3
"""A/B of two graphslam binaries on the same files, interleaved (A, B, A, B, ...) so that a shared machine's load
falls on both alike; medians of the runs.

    bench/ab.py OLD_BINARY NEW_BINARY [--runs 7] [--init file] [--data DIR] [FILE_OR_NAME ...]

Names are looked up as DATA/g2o/NAME.g2o (default DATA: $GRAPHSLAM_DATA or ../shared/datasets beside the
repository); default files M3500, intel, city10000, dlr. Prints one markdown row per file: median
seconds_optimize and median whole-process wall time of each binary, their ratio (new / old), iterations and
final χ² of each (they must agree to 1e-4 relative; a difference is flagged).
"""
import argparse
import json
import os
import statistics
import subprocess
import sys
import time


def run(binary, path, init):
    t = time.perf_counter()
    out = subprocess.run([binary, "solve", path, "--init", init, "--json"], check=True, capture_output=True, text=True)
    wall = time.perf_counter() - t
    j = json.loads(out.stdout)
    return j["seconds_optimize"], wall, j["iterations"], j["chi2_final"]


def main():
    here = os.path.dirname(os.path.abspath(__file__))
    ap = argparse.ArgumentParser()
    ap.add_argument("old")
    ap.add_argument("new")
    ap.add_argument("files", nargs="*")
    ap.add_argument("--runs", type=int, default=7)
    ap.add_argument("--init", default="file")
    ap.add_argument("--data", default=os.environ.get("GRAPHSLAM_DATA", os.path.join(here, "..", "..", "shared", "datasets")))
    a = ap.parse_intermixed_args()
    files = a.files or ["M3500", "intel", "city10000", "dlr"]
    print(f"runs {a.runs} each, interleaved, --init {a.init}, load {open('/proc/loadavg').read().split()[:3]}")
    print("| file | optimize s old | optimize s new | new / old | process s old | process s new | new / old | iterations old → new | χ² old | χ² new |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    for f in files:
        path = f if os.path.exists(f) else os.path.join(a.data, "g2o", f + ".g2o")
        res = {"old": [], "new": []}
        for _ in range(a.runs):
            for k, b in (("old", a.old), ("new", a.new)):
                res[k].append(run(b, path, a.init))
        med = {k: (statistics.median(r[0] for r in v), statistics.median(r[1] for r in v)) for k, v in res.items()}
        it = {k: v[0][2] for k, v in res.items()}
        chi = {k: v[0][3] for k, v in res.items()}
        flag = "" if abs(chi["new"] - chi["old"]) <= 1e-4 * abs(chi["old"]) else " (differs > 1e-4)"
        name = os.path.basename(path)
        print(f"| {name} | {med['old'][0]:.4f} | {med['new'][0]:.4f} | {med['new'][0] / med['old'][0]:.2f} | "
              f"{med['old'][1]:.4f} | {med['new'][1]:.4f} | {med['new'][1] / med['old'][1]:.2f} | "
              f"{it['old']} → {it['new']} | {chi['old']:.6f} | {chi['new']:.6f}{flag} |")
        sys.stdout.flush()


if __name__ == "__main__":
    main()
