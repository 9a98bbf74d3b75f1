#!/usr/bin/env python3
"""Where the default stopping tests end a run, against the same run driven to 10⁻¹² of χ² (no third-party
modules; DESIGN 55).

For each file (the shared pose graphs and Victoria Park, then the lab worlds of the given seeds, simulated
into a temporary folder) and each start (the file's, `--init file`, and the default one): iterations of
the default run and of the tight run, the default run's χ² above the tight one's (relative), its stop
reason, the last two step-norm ratios (a step over the one before), and the position MAE of both where
the world has a ground truth.

usage: bench/stop_survey.py [--bin PATH] [--data DIR] [--seeds 1-10] [--worlds lab1,lab2,lab3]
"""
import argparse
import json
import os
import subprocess
import sys
import tempfile

SHARED = ["g2o/M3500.g2o", "g2o/intel.g2o", "g2o/city10000.g2o", "g2o/dlr.g2o",
          "g2o/simulation-pose-pose.g2o", "g2o/simulation-pose-landmark.g2o",
          "victoria_park/victoria_park.txt"]


def solve(binary, path, extra):
    r = subprocess.run([binary, "solve", path, "--json"] + extra, capture_output=True, text=True)
    if r.returncode != 0:
        sys.exit(f"{binary} solve {path} {' '.join(extra)} failed ({r.returncode}):\n{r.stderr}")
    return json.loads(r.stdout)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--bin", default="target/release/graphslam")
    ap.add_argument("--data", default=os.environ.get("GRAPHSLAM_DATA", "../shared/datasets"))
    ap.add_argument("--seeds", default="1-10")
    ap.add_argument("--worlds", default="lab1,lab2,lab3")
    a = ap.parse_args()
    lo, _, hi = a.seeds.partition("-")
    seeds = range(int(lo), int(hi or lo) + 1)
    tight = ["--relative-decrease", "1e-12", "--max-iterations", "300"]
    print("| file | start | iterations (tight) | χ² above tight | stop | last step ratios | MAE x (tight) |")
    print("|---|---|---|---|---|---|---|")
    with tempfile.TemporaryDirectory() as tmp:
        files = [os.path.join(a.data, f) for f in SHARED if os.path.exists(os.path.join(a.data, f))]
        for world in a.worlds.split(","):
            for seed in seeds:
                path = os.path.join(tmp, f"{world}_{seed}.g2o")
                subprocess.run([a.bin, "simulate", world, "--seed", str(seed), "--out", path],
                               capture_output=True, check=True)
                files.append(path)
        for path in files:
            for start in (["--init", "file"], []):
                d, t = solve(a.bin, path, start), solve(a.bin, path, start + tight)
                norms = [i["step_norm"] for i in d["trace"][1:]]
                ratios = [n / m for m, n in zip(norms, norms[1:]) if m > 0][-2:]
                above = (d["chi2_final"] - t["chi2_final"]) / t["chi2_final"]
                mae = (f"{d['mae'][0]:.4f} ({t['mae'][0]:.4f})" if d.get("mae") else "—")
                print(f"| {os.path.basename(path)} | {'file' if start else 'default'} | "
                      f"{d['iterations']} ({t['iterations']}) | {above:.1e} | {d['stop_reason']} | "
                      f"{', '.join(f'{r:.2g}' for r in ratios)} | {mae} |", flush=True)


if __name__ == "__main__":
    main()
