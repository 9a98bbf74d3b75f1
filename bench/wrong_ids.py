#!/usr/bin/env python3
"""The lab worlds with wrong landmark ids on a fraction of the sightings, solved with `--robust auto`,
against the clean run (no third-party modules).

For each world and seed: `graphslam simulate WORLD --seed S`, `graphslam corrupt --kind sightings
--outliers F --seed S`, then the clean file solved plainly and the corrupted one with `--robust auto`
(lab3 with its true motion noise typed in, the hand-tuned run, as its default noise does not converge).
Prints per run: the position MAE (x, y) of both and their ratios, how many planted wrong ids were rejected
or moved, how many moves went to the true landmark, how many true sightings were rejected or moved, how
many rejected sightings were restored to their own landmark, and the totals; with --no-reassociate the rejected sightings stay rejected (the previous behaviour).

usage: bench/wrong_ids.py [--bin PATH] [--fraction 0.05] [--seeds 1-5] [--worlds lab1,lab2,lab3]
                          [--no-reassociate] [--default-noise]

--default-noise solves lab3 with the noise its file states (ten times too loose for its odometry), the
run the lab shows failing, instead of the tuned one.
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


def solve(binary, path, extra):
    return json.loads(run([binary, "solve", path, "--json"] + extra))


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--bin", default="target/release/graphslam")
    ap.add_argument("--fraction", type=float, default=0.05)
    ap.add_argument("--seeds", default="1-5")
    ap.add_argument("--worlds", default="lab1,lab2,lab3")
    ap.add_argument("--no-reassociate", action="store_true")
    ap.add_argument("--default-noise", action="store_true")
    a = ap.parse_args()
    lo, _, hi = a.seeds.partition("-")
    seeds = range(int(lo), int(hi or lo) + 1)
    extra = ["--no-reassociate"] if a.no_reassociate else []
    print("| world | seed | clean MAE x, y m | corrupted MAE x, y m | ratio x, y | wrong ids | rejected | "
          "moved | to the true landmark | true rejected | true moved | restored |")
    print("|---|---|---|---|---|---|---|---|---|---|---|---|")
    worst = 0.0
    totals = [0] * 7
    with tempfile.TemporaryDirectory() as tmp:
        for world in a.worlds.split(","):
            for seed in seeds:
                clean = os.path.join(tmp, f"{world}_{seed}.g2o")
                bad = os.path.join(tmp, f"{world}_{seed}_c.g2o")
                run([a.bin, "simulate", world, "--seed", str(seed), "--out", clean])
                run([a.bin, "corrupt", clean, "--kind", "sightings", "--outliers", str(a.fraction),
                     "--seed", str(seed), "--out", bad])
                with open(bad + ".outliers.json") as f:
                    planted = {e["factor"]: e for e in json.load(f)["false_factors"]}
                tuned = [] if a.default_noise else TUNED.get(world, [])
                c = solve(a.bin, clean, tuned)
                r = solve(a.bin, bad, tuned + ["--robust", "auto"] + extra)
                o = r.get("outliers") or {"factors": []}
                rejected = {e["factor"] for e in o["factors"] if e["rejected"]}
                moves = [m for m in o.get("reassociated", []) if m["kept"] and not m["restored"]]
                moved = {m["factor"] for m in moves}
                restored = sum(1 for m in o.get("reassociated", []) if m["restored"])
                to_true = sum(1 for m in moves
                              if m["factor"] in planted and planted[m["factor"]]["true_ids"][-1] == m["to"])
                n = [len(planted), len(rejected & set(planted)), len(moved & set(planted)), to_true,
                     len(rejected - set(planted)), len(moved - set(planted)), restored]
                totals = [t + x for t, x in zip(totals, n)]
                rx, ry = (r["mae"][k] / c["mae"][k] for k in range(2))
                worst = max(worst, rx, ry)
                print(f"| {world} | {seed} | {c['mae'][0]:.4f}, {c['mae'][1]:.4f} | {r['mae'][0]:.4f}, "
                      f"{r['mae'][1]:.4f} | {rx:.3f}, {ry:.3f} | {' | '.join(map(str, n))} |")
    print(f"\nwrong ids {totals[0]}: rejected {totals[1]}, moved {totals[2]} ({totals[3]} to the true landmark); "
          f"true sightings rejected {totals[4]}, moved {totals[5]}, restored after rejection {totals[6]}; "
          f"worst MAE ratio {worst:.3f}")


if __name__ == "__main__":
    main()
