#!/usr/bin/env bash
# Data association on the lab worlds, ids hidden, beside the known-id runs (docs/BENCHMARKS.md, "Data
# association"). Usage: bench/assoc.sh [SEEDS] [extra solve flags for the hidden runs…]
# e.g. bench/assoc.sh 20, bench/assoc.sh 20 --associate nn, bench/assoc.sh 20 --gate 0.95
set -euo pipefail
cd "$(dirname "$0")/.."
B=${GRAPHSLAM:-target/release/graphslam}
SEEDS=${1:-20}
shift || true
EXTRA=("$@")
TMP=$(mktemp -d)
trap 'rm -rf "$TMP"' EXIT
for world in lab1 lab2 lab3; do
  flags=(--algorithm graphslam)
  # lab3 tuned, as the demo's lab3-tuned case: the robot's true motion noise and 50 iterations.
  [ "$world" = lab3 ] && flags+=(--motion-noise 0.05,0.05,0.01 --max-iterations 50)
  for seed in $(seq 1 "$SEEDS"); do
    "$B" simulate "$world" --seed "$seed" --out "$TMP/k.g2o" 2>/dev/null
    "$B" simulate "$world" --seed "$seed" --hide-ids --out "$TMP/h.g2o" 2>/dev/null
    k=$("$B" solve "$TMP/k.g2o" "${flags[@]}" --json)
    h=$("$B" solve "$TMP/h.g2o" "${flags[@]}" "${EXTRA[@]}" --json)
    printf '%s\t%s\t%s\t%s\n' "$world" "$seed" "$k" "$h"
  done
done > "$TMP/rows.tsv"
python3 - "$TMP/rows.tsv" <<'PY'
import json, sys
rows = {}
for line in open(sys.argv[1]):
    w, seed, k, h = line.rstrip("\n").split("\t")
    rows.setdefault(w, []).append((int(seed), json.loads(k), json.loads(h)))
pmae = lambda r: 0.5 * (r["mae"][0] + r["mae"][1])
print("| world | seeds | sightings to true landmark (mean / worst) | false merges | mixed | missed merges | landmarks found / true | position MAE known → hidden (mean) | worst MAE ratio | time hidden (mean s) |")
print("|---|---|---|---|---|---|---|---|---|---|")
for w, rs in rows.items():
    fr = [h["association"]["truth"]["correct_fraction"] for _, _, h in rs]
    fm = sum(h["association"]["truth"]["false_merges"] for _, _, h in rs)
    mx = sum(h["association"]["truth"]["mixed_landmarks"] for _, _, h in rs)
    mm = sum(h["association"]["truth"]["missed_merges"] for _, _, h in rs)
    lf = sum(h["association"]["landmarks"] for _, _, h in rs) / len(rs)
    lt = sum(h["association"]["truth"]["true_landmarks"] for _, _, h in rs) / len(rs)
    mk = sum(pmae(k) for _, k, _ in rs) / len(rs)
    mh = sum(pmae(h) for _, _, h in rs) / len(rs)
    ratio = max(pmae(h) / pmae(k) for _, k, h in rs)
    worst_seed = max(rs, key=lambda r: pmae(r[2]) / pmae(r[1]))[0]
    t = sum(h["seconds_total"] for _, _, h in rs) / len(rs)
    print(f"| {w} | {len(rs)} | {100*sum(fr)/len(fr):.2f} % / {100*min(fr):.2f} % | {fm} | {mx} | {mm} | {lf:.1f} / {lt:.1f} | {mk:.4f} → {mh:.4f} m | {ratio:.3f} (seed {worst_seed}) | {t:.3f} |")
PY
