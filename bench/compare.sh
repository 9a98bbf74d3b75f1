#!/usr/bin/env bash
# Side-by-side timing of graphslam against g2o, GTSAM and factrs, measured in one run.
#
# For each data set, every tool runs N times (default 5), interleaved (run 1 of every tool on every data set,
# then run 2, ...), so that a slow phase of a shared machine hits all tools alike. The table gives the
# median optimizer time of each tool and its ratio to graphslam's median (tool / graphslam: above 1 means
# graphslam is faster), each tool's fastest run (this machine runs memory-bound work at one of two speeds
# drawn per process, docs/BENCHMARKS.md "This machine's two speeds", so a median of few runs can fall in
# either), and the time per iteration (the tools stop on different tests, so their iteration counts differ).
# Every tool times its optimizer in-process, one-time symbolic analysis included; loading the file is
# excluded:
#   graphslam  `graphslam solve FILE --init file --json`, field seconds_optimize (LM, default options, from the
#              file's estimate as the other tools start)
#   graphslam-auto  `graphslam solve FILE --json`: graphslam as a user runs it, whose default `--init auto`
#              starts from the chordal estimate where the graph has loop closures; its time is
#              seconds_init + seconds_optimize, so the start is paid for
#   g2o        bench/reference/g2o_lm.py   (g2opy, LM, first pose fixed)
#   gtsam      bench/reference/gtsam_lm.py (GTSAM LM, prior on the first pose; pose graphs only)
#   factrs     bench/factrs-cmp            (factrs 0.3 LM via its own g2o loader; pose graphs only)
# χ² final is g2o's Σ eᵀΩe over the file's edges, evaluated on each tool's estimate.
#
# The Python tools need a virtual environment (outside the repository):
#   python3 -m venv /work/.venv-ref && /work/.venv-ref/bin/pip install gtsam g2opy numpy scipy
# A tool that is missing or fails is shown as n/a, with the reason below the table.
#
# usage: bench/compare.sh [--runs N] [--venv DIR] [--data DIR] [--out DIR] [--tools LIST] [--no-build]
#                         [DATASET ...]
#   DATASET   a path, or a name looked up as DATA/g2o/NAME.g2o
#             (default: dlr intel M3500 simulation-pose-landmark simulation-pose-pose)
#   --runs N  runs per tool and data set (default 5)
#   --venv    Python venv with gtsam and g2opy (default: $VENV_REF or /work/.venv-ref)
#   --data    data folder (default: $GRAPHSLAM_DATA or <repo>/../shared/datasets)
#   --out     where raw outputs and table.md go (default: <repo>/target/bench-compare)
#   --tools   comma-separated subset of graphslam,graphslam-auto,g2o,gtsam,factrs (default: all)
#   --no-build  use the existing release binaries instead of building them
set -u

repo=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
runs=5
venv=${VENV_REF:-/work/.venv-ref}
data=${GRAPHSLAM_DATA:-$repo/../shared/datasets}
out=$repo/target/bench-compare
tools=graphslam,graphslam-auto,g2o,gtsam,factrs
build=1
datasets=()

while [ $# -gt 0 ]; do
    case "$1" in
        --runs) runs=$2; shift 2 ;;
        --venv) venv=$2; shift 2 ;;
        --data) data=$2; shift 2 ;;
        --out) out=$2; shift 2 ;;
        --tools) tools=$2; shift 2 ;;
        --no-build) build=0; shift ;;
        -h | --help) sed -n '2,/^set -u/p' "$0" | sed '$d; s/^# \{0,1\}//'; exit 0 ;;
        -*) echo "compare.sh: unknown option $1 (see --help)" >&2; exit 2 ;;
        *) datasets+=("$1"); shift ;;
    esac
done
case "$runs" in '' | *[!0-9]* | 0) echo "compare.sh: --runs needs a positive integer" >&2; exit 2 ;; esac
[ ${#datasets[@]} -eq 0 ] && datasets=(dlr intel M3500 simulation-pose-landmark simulation-pose-pose)

files=()
for d in "${datasets[@]}"; do
    if [ -f "$d" ]; then
        files+=("$(cd "$(dirname "$d")" && pwd)/$(basename "$d")")
    elif [ -f "$data/g2o/$d.g2o" ]; then
        files+=("$(cd "$data/g2o" && pwd)/$d.g2o")
    else
        echo "compare.sh: data set '$d' not found (as a path or as $data/g2o/$d.g2o)" >&2
        exit 2
    fi
done

rm -rf "$out/raw"
mkdir -p "$out/raw"
unavailable="$out/raw/unavailable.txt"
: >"$unavailable"
want() { case ",$tools," in *",$1,"*) return 0 ;; *) return 1 ;; esac; }
absent() { echo "$1	$2" >>"$unavailable"; echo "compare.sh: $1 not available: $2" >&2; }

# --- tools -----------------------------------------------------------------------------------------------
graphslam_bin=$repo/target/release/graphslam
factrs_bin=$repo/bench/factrs-cmp/target/release/factrs-cmp
py=$venv/bin/python
active=()

if want graphslam || want graphslam-auto; then
    if [ $build = 1 ]; then
        echo "building graphslam (release)..." >&2
        (cd "$repo" && cargo build --release --quiet --bin graphslam) >&2 || true
    fi
    for t in graphslam graphslam-auto; do
        want $t || continue
        if [ -x "$graphslam_bin" ]; then active+=($t); else absent $t "no binary at $graphslam_bin"; fi
    done
fi
if want g2o || want gtsam; then
    if [ ! -x "$py" ]; then
        want g2o && absent g2o "no Python venv at $venv (python3 -m venv $venv && $venv/bin/pip install gtsam g2opy numpy scipy)"
        want gtsam && absent gtsam "no Python venv at $venv (python3 -m venv $venv && $venv/bin/pip install gtsam g2opy numpy scipy)"
    else
        if want g2o; then
            if "$py" -c "import g2opy" 2>/dev/null; then active+=(g2o); else absent g2o "g2opy not importable in $venv"; fi
        fi
        if want gtsam; then
            if "$py" -c "import gtsam" 2>/dev/null; then active+=(gtsam); else absent gtsam "gtsam not importable in $venv"; fi
        fi
    fi
fi
if want factrs; then
    if [ $build = 1 ]; then
        echo "building bench/factrs-cmp (release)..." >&2
        cargo build --release --quiet --manifest-path "$repo/bench/factrs-cmp/Cargo.toml" >&2 || true
    fi
    if [ -x "$factrs_bin" ]; then active+=(factrs); else absent factrs "no binary at $factrs_bin (cargo build failed?)"; fi
fi

run_tool() { # tool file -> JSON on stdout (at most 15 minutes each)
    case "$1" in
        graphslam) timeout 900 "$graphslam_bin" solve "$2" --init file --json ;;
        graphslam-auto) timeout 900 "$graphslam_bin" solve "$2" --json ;;
        g2o) timeout 900 "$py" "$repo/bench/reference/g2o_lm.py" "$2" ;;
        gtsam) timeout 900 "$py" "$repo/bench/reference/gtsam_lm.py" "$2" ;;
        factrs) timeout 900 "$factrs_bin" "$2" ;;
    esac
}

# --- interleaved runs ------------------------------------------------------------------------------------
for ((r = 1; r <= runs; r++)); do
    echo "run $r/$runs" >&2
    for f in "${files[@]}"; do
        name=$(basename "$f")
        for t in "${active[@]}"; do
            base="$out/raw/$name.$t"
            # a tool that refused this data set once will refuse it again
            [ -e "$base.failed" ] && continue
            run_tool "$t" "$f" >"$base.$r.json" 2>"$base.$r.err"
            rc=$?
            [ $rc -ne 0 ] && echo "exit $rc: $(grep -v '^[[:space:]]*$' "$base.$r.err" | tail -n 1)" >"$base.failed"
        done
    done
done

# --- table -----------------------------------------------------------------------------------------------
python3 - "$out" "$runs" "${active[*]}" "${files[@]}" <<'PY' | tee "$out/table.md"
import json, os, statistics, sys

out, runs, active, files = sys.argv[1], int(sys.argv[2]), sys.argv[3].split(), sys.argv[4:]
order = ["graphslam", "graphslam-auto", "g2o", "gtsam", "factrs"]
peers = ["g2o", "gtsam", "factrs"]
unavailable = {}
for line in open(os.path.join(out, "raw", "unavailable.txt")):
    tool, _, why = line.rstrip("\n").partition("\t")
    unavailable[tool] = why

def find(obj, key):
    """The value of `key` at the top level or in any nested object (graphslam may nest its summary)."""
    if isinstance(obj, dict):
        if key in obj:
            return obj[key]
        for v in obj.values():
            found = find(v, key)
            if found is not None:
                return found
    return None

def parse(path):
    text = open(path).read()
    try:
        return json.loads(text)
    except ValueError:
        pass
    for line in reversed(text.splitlines()):  # else the last line that is a JSON object
        line = line.strip()
        if line.startswith("{"):
            try:
                return json.loads(line)
            except ValueError:
                continue
    return None

def fmt_chi2(x):
    return "n/a" if x is None else f"{x:.6g}" if abs(x) >= 1e6 else f"{x:.4f}"

rows, notes, summary = [], [], []
for f in files:
    name = os.path.basename(f)
    results = {}
    for tool in order:
        if tool in unavailable or tool not in active:
            if tool in unavailable:
                notes.append(f"{tool} on {name}: {unavailable[tool]}")
            results[tool] = None
            continue
        base = os.path.join(out, "raw", f"{name}.{tool}")
        runs_ok = []
        for r in range(1, runs + 1):
            p = f"{base}.{r}.json"
            if os.path.exists(p):
                j = parse(p)
                if j is not None and find(j, "seconds_optimize") is not None:
                    runs_ok.append(j)
        if os.path.exists(base + ".failed"):
            notes.append(f"{tool} on {name}: {open(base + '.failed').read().strip()}")
        elif not runs_ok:
            first = open(f"{base}.1.json").read().strip()[:120] if os.path.exists(f"{base}.1.json") else ""
            notes.append(f"{tool} on {name}: no JSON with seconds_optimize in its output ({first!r})")
        results[tool] = runs_ok or None
    def values(tool, key):
        rs = results.get(tool)
        vals = [find(j, key) for j in rs] if rs else []
        if key == "seconds_optimize" and tool == "graphslam-auto":  # the start is paid for
            vals = [v + (find(j, "seconds_init") or 0.0) if isinstance(v, (int, float)) else v
                    for v, j in zip(vals, rs)]
        return [v for v in vals if isinstance(v, (int, float))]
    def median(tool, key):
        vals = values(tool, key)
        return statistics.median(vals) if vals else None
    # This machine runs memory-bound work at one of two speeds, drawn per process (BENCHMARKS, "This
    # machine's two speeds"): the fastest run shows each tool's fast mode, where a median of a few runs
    # may fall in either.
    def best(tool):
        vals = values(tool, "seconds_optimize")
        return min(vals) if vals else None
    base_t = median("graphslam", "seconds_optimize")
    # The fastest peer that reaches graphslam's χ² (within 1e-4 relative), against both graphslam rows.
    ref = median("graphslam", "chi2_final")
    fair = [(median(p, "seconds_optimize"), p) for p in peers
            if results.get(p) and ref and median(p, "chi2_final") is not None
            and abs(median(p, "chi2_final") - ref) <= 1e-4 * abs(ref)]
    fair = [x for x in fair if x[0]]
    if fair:
        pt, pname = min(fair)
        mine = [(label, median(t, "seconds_optimize")) for t, label in
                (("graphslam", "from the file's start"), ("graphslam-auto", "default start"))]
        fastest = [(label, best(t)) for t, label in
                   (("graphslam", "file"), ("graphslam-auto", "default"))]
        pb = best(pname)
        summary.append(f"{name}: fastest peer at graphslam's χ² is {pname} ({pt:.4f} s); " + ", ".join(
            f"{label} {pt / g:.2f}×" for label, g in mine if g) + "; fastest runs: " + ", ".join(
            f"{label} {pb / g:.2f}×" for label, g in fastest if g and pb))
    for tool in order:
        if tool not in active and tool not in unavailable:
            continue  # not asked for (--tools)
        t = median(tool, "seconds_optimize")
        if results[tool] is None:
            rows.append([name, tool, "n/a", "n/a", "n/a", "n/a", "n/a", "n/a"])
            continue
        it = median(tool, "iterations")
        ratio = "n/a" if t is None or not base_t else f"{t / base_t:.2f}"
        per_it = "n/a" if t is None or not it else f"{1000 * t / it:.2f}"
        b = best(tool)
        rows.append([name, tool, fmt_chi2(median(tool, "chi2_final")),
                     "n/a" if it is None else f"{it:g}", "n/a" if t is None else f"{t:.4f}",
                     "n/a" if b is None else f"{b:.4f}", ratio, per_it])

print(f"| data set | tool | χ² final | iterations | median optimize s ({runs} runs) | fastest run s "
      "| ratio to graphslam | ms / iteration |")
print("|---|---|---:|---:|---:|---:|---:|---:|")
for r in rows:
    print("| " + " | ".join(r) + " |")
if notes:
    print()
    for n in notes:
        print(f"- n/a: {n}")
if summary:
    print()
    for s in summary:
        print(f"- {s}")
print()
print("graphslam-auto: graphslam's default start (--init auto), its time seconds_init + seconds_optimize. "
      "ratio = tool's median / graphslam's median optimizer time (above 1: graphslam is faster); "
      "ms / iteration = median time / median iterations; fastest runs: the fastest peer's fastest run over "
      "graphslam's.")
PY
