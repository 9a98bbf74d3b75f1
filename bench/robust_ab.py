#!/usr/bin/env python3
"""Two graphslam binaries side by side on corrupted files: `--robust auto`'s time over the clean solve's.

For each corrupted file, RUNS rounds of three runs interleaved (the clean file with BEFORE, the corrupted
file with BEFORE, then with AFTER), so that the machine's slow and fast phases fall on all three alike;
the ratio is each binary's median optimize time over the clean solve's median. A change that also speeds
up the clean solve reads better than it is that way: with --own-clean the clean file is timed with AFTER
too (four runs a round) and each binary's ratio is over its own clean solve. The clean solve starts from
the file's estimate (`--init file`), as the robust one does (see bench/robust_score.py). Prints one line
per file and, at the end, how many files are within 3× and 3.5× and the median ratio, each also by the
fastest runs (this machine draws one of two speeds per process, docs/BENCHMARKS.md). Outcomes are not
compared here: `graphslam solve FILE --robust auto --json` before and after for that.

usage: bench/robust_ab.py [--runs 5] [--json OUT] [--own-clean] BEFORE AFTER CLEAN.g2o CORRUPTED.g2o [...]
"""
import argparse
import json
import os
import statistics
import subprocess


def optimize(binary, path, robust):
    cmd = [binary, "solve", path, "--json"]
    cmd += ["--robust", "auto"] if robust else ["--init", "file"]
    out = subprocess.run(cmd, capture_output=True, text=True, check=True).stdout
    d = json.loads(out)
    return d["seconds_optimize"], d["iterations"]


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--runs", type=int, default=5)
    ap.add_argument("--json", help="write the rows here")
    ap.add_argument(
        "--own-clean",
        action="store_true",
        help="time the clean file with AFTER too; each ratio over its own binary's clean solve",
    )
    ap.add_argument("before")
    ap.add_argument("after")
    ap.add_argument("clean")
    ap.add_argument("corrupted", nargs="+")
    a = ap.parse_args()
    rows = []
    for f in a.corrupted:
        clean, clean_after, before, after = [], [], [], []
        for _ in range(a.runs):
            clean.append(optimize(a.before, a.clean, False)[0])
            if a.own_clean:
                clean_after.append(optimize(a.after, a.clean, False)[0])
            t, its_before = optimize(a.before, f, True)
            before.append(t)
            t, its_after = optimize(a.after, f, True)
            after.append(t)
        c = statistics.median(clean)
        c_after = statistics.median(clean_after) if a.own_clean else c
        row = {
            "file": os.path.basename(f),
            "clean_s": c,
            "clean_after_s": c_after,
            "before": statistics.median(before) / c,
            "after": statistics.median(after) / c_after,
            # Fastest runs over fastest runs: this machine draws one of two speeds per process
            # (docs/BENCHMARKS.md, "This machine's two speeds"), and a median of few runs may fall in either.
            "before_fastest": min(before) / min(clean),
            "after_fastest": min(after) / min(clean_after or clean),
            "iterations_before": its_before,
            "iterations_after": its_after,
        }
        rows.append(row)
        print(
            f"{row['file']}: clean {c:.4f}"
            + (f"/{c_after:.4f}" if a.own_clean else "")
            + f" s, before {row['before']:.2f}x ({its_before} iterations), "
            f"after {row['after']:.2f}x ({its_after}); fastest runs {row['before_fastest']:.2f}x, "
            f"{row['after_fastest']:.2f}x",
            flush=True,
        )
    for limit in (3.0, 3.5):
        b = sum(r["before"] <= limit for r in rows)
        n = sum(r["after"] <= limit for r in rows)
        bf = sum(r["before_fastest"] <= limit for r in rows)
        nf = sum(r["after_fastest"] <= limit for r in rows)
        print(f"within {limit}x: before {b}, after {n} of {len(rows)} (fastest runs: {bf}, {nf})")
    print(
        f"median: before {statistics.median(r['before'] for r in rows):.2f}, "
        f"after {statistics.median(r['after'] for r in rows):.2f}"
    )
    if a.json:
        with open(a.json, "w") as out:
            json.dump(rows, out, indent=1)


if __name__ == "__main__":
    main()
