#!/usr/bin/env python3
"""The lab worlds started far from the truth against the same worlds started at it (no third-party modules).

For each world and seed: `graphslam simulate WORLD --seed S` and the same with `--start X,Y,THETA` (the whole
dead-reckoned initial estimate moved and turned so that it starts there), both solved with the default
options (lab3 with its true motion noise typed in, as the lab does). A pair agrees when the final χ² is within
1e-4 relative and each of the three MAE components within 1 %. Prints the pairs that do not, then the count.
Exit status 1 when any pair does not agree.

usage: bench/far_start.py [--bin PATH] [--seeds 1-20] [--worlds lab1,lab2,lab3] [--start 10,10,1.5707963]
"""
import argparse
import json
import os
import subprocess
import sys
import tempfile

TUNED = {"lab3": ["--motion-noise", "0.05,0.05,0.01"]}


def run(cmd):
    r = subprocess.run(cmd, capture_output=True, text=True)
    if r.returncode != 0:
        sys.exit(f"{' '.join(cmd)} failed ({r.returncode}):\n{r.stderr}")
    return r.stdout


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--bin", default="target/release/graphslam")
    ap.add_argument("--seeds", default="1-20")
    ap.add_argument("--worlds", default="lab1,lab2,lab3")
    ap.add_argument("--start", default="10,10,1.5707963")
    a = ap.parse_args()
    lo, _, hi = a.seeds.partition("-")
    seeds = range(int(lo), int(hi or lo) + 1)
    pairs = differ = 0
    with tempfile.TemporaryDirectory() as tmp:
        for world in a.worlds.split(","):
            for seed in seeds:
                out = []
                for start in (None, a.start):
                    path = os.path.join(tmp, f"{world}_{seed}_{'far' if start else 'true'}.g2o")
                    cmd = [a.bin, "simulate", world, "--seed", str(seed), "--out", path]
                    run(cmd + (["--start", start] if start else []))
                    out.append(json.loads(run([a.bin, "solve", path, "--json"] + TUNED.get(world, []))))
                true, far = out
                pairs += 1
                rel = abs(far["chi2_final"] - true["chi2_final"]) / true["chi2_final"]
                ratio = [far["mae"][k] / true["mae"][k] for k in range(3)]
                if rel > 1e-4 or max(abs(r - 1) for r in ratio) > 0.01:
                    differ += 1
                    print(f"{world} seed {seed}: chi2 {true['chi2_final']:.6f} from the truth, "
                          f"{far['chi2_final']:.6f} from {a.start}; MAE ratios "
                          f"{', '.join(f'{r:.3f}' for r in ratio)}")
    print(f"{pairs} pairs from {a.start}: {pairs - differ} agree, {differ} differ")
    sys.exit(1 if differ else 0)


if __name__ == "__main__":
    main()
