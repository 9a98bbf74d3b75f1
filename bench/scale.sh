#!/usr/bin/env bash
# Scale benchmark: Manhattan worlds of N = 10⁴, 10⁵, 10⁶ poses (seed 1), each solved end to end by
# `graphslam solve FILE --json --output OUT` under `/usr/bin/time -v`, and one markdown table.
#
#   bench/scale.sh [--dir DIR] [--bin GRAPHSLAM] [--sizes "10000 100000 1000000"] [--seed S] [--init INIT]
#
#   --dir     where the worlds are generated (once, then reused) and the results kept (default target/scale)
#   --bin     the graphslam binary (default target/release/graphslam, built if missing)
#   --sizes   the pose counts (default 10⁴, 10⁵, 10⁶)
#   --seed    the worlds' seed (default 1)
#   --init    the solve's --init (default auto: the chordal start on these worlds)
#
# Columns: read, init (the start), optimize and write seconds as the JSON report gives them (seconds_read,
# seconds_init, seconds_optimize, seconds_write), wall seconds and peak resident memory from /usr/bin/time,
# CPU seconds (user + system) from /usr/bin/time, χ² / dof with dof = 3·(edges − free poses), and the growth exponents of total wall time and of time per
# iteration fitted by least squares on log t against log N. The machine's load is printed first: on a shared
# machine, say so beside the figures.
set -euo pipefail

repo=$(cd "$(dirname "$0")/.." && pwd)
dir=$repo/target/scale
bin=$repo/target/release/graphslam
sizes="10000 100000 1000000"
seed=1
init=auto
while [ $# -gt 0 ]; do
    case "$1" in
        --dir) dir=$2; shift 2 ;;
        --bin) bin=$2; shift 2 ;;
        --sizes) sizes=$2; shift 2 ;;
        --seed) seed=$2; shift 2 ;;
        --init) init=$2; shift 2 ;;
        -h|--help) sed -n 2,17p "$0"; exit 0 ;;
        *) echo "scale.sh: unknown argument '$1'" >&2; exit 2 ;;
    esac
done
[ -x /usr/bin/time ] || { echo "scale.sh: needs /usr/bin/time (GNU time, for the peak memory)" >&2; exit 2; }
if [ ! -x "$bin" ]; then
    (cd "$repo" && cargo build --release --quiet)
fi
mkdir -p "$dir"

echo "commit $(cd "$repo" && git rev-parse --short HEAD 2>/dev/null || echo unknown), $(nproc) cores, load $(cut -d' ' -f1-3 /proc/loadavg)"
for n in $sizes; do
    world=$dir/manhattan-$n-s$seed.g2o
    if [ ! -f "$world" ]; then
        "$bin" simulate manhattan --poses "$n" --seed "$seed" --out "$world" > /dev/null
    fi
    out=$dir/manhattan-$n-s$seed.solved.g2o
    rm -f "$out"
    /usr/bin/time -v "$bin" solve "$world" --init "$init" --json --output "$out" \
        > "$dir/manhattan-$n-s$seed.json" 2> "$dir/manhattan-$n-s$seed.time"
done

python3 - "$dir" "$seed" $sizes <<'EOF'
import json, math, re, sys
dir, seed, sizes = sys.argv[1], sys.argv[2], [int(s) for s in sys.argv[3:]]
rows = []
for n in sizes:
    j = json.load(open(f"{dir}/manhattan-{n}-s{seed}.json"))
    t = open(f"{dir}/manhattan-{n}-s{seed}.time").read()
    wall = re.search(r"Elapsed \(wall clock\) time \(h:mm:ss or m:ss\): (\S+)", t).group(1)
    secs = 0.0
    for part in wall.split(":"):
        secs = secs * 60 + float(part)
    cpu = sum(float(re.search(rf"{k} time \(seconds\): (\S+)", t).group(1)) for k in ("User", "System"))
    rss = int(re.search(r"Maximum resident set size \(kbytes\): (\d+)", t).group(1)) * 1024
    it = max(j["iterations"], 1)
    dof = 3 * (j["factors"] - (j["poses"] - 1))
    rows.append(dict(n=n, edges=j["factors"], read=j.get("seconds_read", float("nan")),
                     init=j["seconds_init"], opt=j["seconds_optimize"], write=j.get("seconds_write", float("nan")),
                     it=j["iterations"], per=j["seconds_optimize"] / it, wall=secs, cpu=cpu, rss=rss,
                     chi2=j["chi2_final"], ratio=j["chi2_final"] / dof, start=j["init"], stop=j["stop_reason"]))

def fit(key):
    xs = [math.log(r["n"]) for r in rows]
    ys = [math.log(r[key]) for r in rows]
    if len(xs) < 2:
        return float("nan")
    mx, my = sum(xs) / len(xs), sum(ys) / len(ys)
    return sum((x - mx) * (y - my) for x, y in zip(xs, ys)) / sum((x - mx) ** 2 for x in xs)

print()
print("| poses | edges | read s | init s | optimize s | write s | iterations | s / iteration | total wall s | CPU s | peak RSS | final χ² | χ² / dof | start, stop |")
print("|---|---|---|---|---|---|---|---|---|---|---|---|---|---|")
for r in rows:
    print(f"| {r['n']} | {r['edges']} | {r['read']:.2f} | {r['init']:.2f} | {r['opt']:.2f} | {r['write']:.2f} | "
          f"{r['it']} | {r['per']:.2f} | {r['wall']:.2f} | {r['cpu']:.2f} | {r['rss'] / 2**20:.0f} MiB | {r['chi2']:.2f} | "
          f"{r['ratio']:.4f} | {r['start']}, {r['stop']} |")
print()
print(f"growth exponent over N = {sizes[0]}..{sizes[-1]} (log-log least squares): total wall time N^{fit('wall'):.2f}, "
      f"time per iteration N^{fit('per'):.2f}")
EOF
