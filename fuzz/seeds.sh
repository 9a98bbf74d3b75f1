#!/usr/bin/env bash
# Build the seed corpora in fuzz/corpus/TARGET/ from small slices of the shared data sets (never committed):
# a few vertices and the edges among them for the graph files, the first seconds of each data set's logs.
# Data: $GRAPHSLAM_DATA, else ../shared/datasets beside the checkout (as the tests find it).
# Usage: fuzz/seeds.sh [TARGET...]   (default: every target). Idempotent: rewrites the seed files.
set -euo pipefail
here="$(cd "$(dirname "$0")" && pwd)"
root="$(dirname "$here")"
data="${GRAPHSLAM_DATA:-$root/../shared/datasets}"
[ -d "$data" ] || { echo "seeds.sh: no data sets at $data (set GRAPHSLAM_DATA)" >&2; exit 1; }
corpus="$here/corpus"
targets=("$@")
[ ${#targets[@]} -gt 0 ] || targets=(g2o toro gtsam plaza utias freiburg solve)

# Keep the first N pose and N landmark vertices of a graph file and the edges whose ids are all kept (a third
# field that is not an integer is a measurement: unary factor), and up to N landmarks those poses see. A file
# without vertex lines keeps ids < N.
slice_graph() { # FILE N
    awk -v n="$2" '
    function isint(s) { return s ~ /^-?[0-9]+$/ }
    FNR == 1 { pass++ }
    pass == 1 {
        if ($1 ~ /^VERTEX/) {
            anyv = 1
            if ($1 ~ /XY$/) landmark[$2] = 1
            else if (cnt++ < n) keep[$2] = 1
        }
        next
    }
    pass == 2 {
        # second pass: the landmarks the kept poses see
        if (isint($3) && ($2 in keep) && ($3 in landmark) && !($3 in keep) && lm++ < n) keep[$3] = 1
        next
    }
    {
        if (!anyv) { ok = isint($2) && $2 < n && (!isint($3) || $3 < n) }
        else if ($1 ~ /^VERTEX/ || $1 ~ /TRUTH/) { ok = ($2 in keep) }
        else if ($1 ~ /^(EDGE|GRAPHSLAM_|ODOMETRY|LANDMARK|BR|FIX|EQUIV)/ && isint($2)) {
            ok = ($2 in keep) && (!isint($3) || ($3 in keep) || $1 ~ /^(LANDMARK|BR)$/)
        } else { ok = 1 }
        if (ok) print
    }' "$1" "$1" "$1"
}

# Lines of a CSV/whitespace log whose first column (time) is before START + SECONDS, every STEP-th one,
# keeping a header line.
window() { # FILE START SECONDS STEP
    awk -v t0="$2" -v dt="$3" -v step="$4" '
    $1 !~ /^[-+0-9. ]/ { print; next }
    { split($0, f, /[ ,\t]+/); t = (f[1] == "") ? f[2] : f[1] }
    t + 0 < t0 + dt && (k++ % step) == 0 { print }' "$1"
}
first_time() { awk -F'[ ,\t]+' '$1 ~ /^[0-9]/ { print $1; exit } $2 ~ /^[0-9]/ { print $2; exit }' "$1"; }

seed() { # TARGET NAME (content on stdin)
    mkdir -p "$corpus/$1"
    cat > "$corpus/$1/$2"
}
# A multi-file seed: an option byte, then the parts separated by NUL bytes.
seed_set() { # TARGET NAME OPTBYTE FILE...
    local t="$1" name="$2" opt="$3"
    shift 3
    {
        printf "\\x$opt"
        local first=1
        for f in "$@"; do
            [ $first = 1 ] || printf '\0'
            first=0
            cat "$f"
        done
    } | seed "$t" "$name"
}


for t in "${targets[@]}"; do
    rm -rf "${corpus:?}/$t"
    case "$t" in
    g2o | solve)
        tmp="$(mktemp -d)"
        for f in "$data"/g2o/*.g2o; do slice_graph "$f" 8 > "$tmp/$(basename "$f" .g2o)"; done
        bin="$root/target/release/graphslam"
        [ -x "$bin" ] || (cd "$root" && cargo build --release --quiet)
        for w in lab1 lab2 lab3; do
            "$bin" simulate "$w" --gps 1,3 --compass 0.1,2 --gyro 0.01 --ranges 0.5,1 --out "$tmp/$w.g2o" >/dev/null 2>&1
            slice_graph "$tmp/$w.g2o" 6 > "$tmp/$w-sensors"
            rm "$tmp/$w.g2o"
        done
        "$bin" simulate lab1 --ranges 0.5 --out "$tmp/lab1.g2o" >/dev/null 2>&1
        slice_graph "$tmp/lab1.g2o" 6 > "$tmp/lab1-ranges"
        rm "$tmp/lab1.g2o"
        for f in "$tmp"/*; do
            if [ "$t" = g2o ]; then seed g2o "$(basename "$f")" < "$f"
            else
                for opt in 00 01 05 0b; do { printf "\\x$opt"; cat "$f"; } | seed solve "$(basename "$f")-$opt"; done
            fi
        done
        rm -rf "$tmp"
        ;;
    toro)
        for f in "$data"/toro/*; do slice_graph "$f" 10 | seed toro "$(basename "$f")"; done
        ;;
    gtsam)
        head -n 40 "$data/victoria_park/victoria_park.txt" | seed gtsam victoria_park
        slice_graph "$data/toro/example.graph" 10 | seed gtsam example
        ;;
    plaza)
        p="$data/plaza/Plaza1"
        tmp="$(mktemp -d)"
        t0="$(first_time "${p}_TD.txt")"
        window "${p}_DR.txt" "$t0" 6 1 > "$tmp/dr"
        window "${p}_TD.txt" "$t0" 6 1 > "$tmp/td"
        window "${p}_GT.csv" "$t0" 6 1 > "$tmp/gt"
        cp "${p}_TL.csv" "$tmp/tl"
        seed_set plaza full 00 "$tmp/dr" "$tmp/td" "$tmp/gt" "$tmp/tl"
        seed_set plaza shared-scale 0b "$tmp/dr" "$tmp/td" "$tmp/gt" "$tmp/tl"
        seed_set plaza per-beacon 04 "$tmp/dr" "$tmp/td" "$tmp/gt" "$tmp/tl"
        seed_set plaza no-truth 00 "$tmp/dr" "$tmp/td"
        rm -rf "$tmp"
        ;;
    utias)
        u="$data/utias_mrclam1"
        tmp="$(mktemp -d)"
        t0="$(first_time "$u/Measurement.csv")"
        window "$u/Odometry.csv" "$t0" 2 8 > "$tmp/odo"
        window "$u/Measurement.csv" "$t0" 2 1 > "$tmp/meas"
        window "$u/Groundtruth.csv" "$t0" 2 8 > "$tmp/gt"
        seed_set utias full 00 "$tmp/odo" "$tmp/meas" "$u/Barcodes.csv" "$tmp/gt" "$u/Landmark_Groundtruth.csv"
        seed_set utias no-truth 00 "$tmp/odo" "$tmp/meas" "$u/Barcodes.csv"
        rm -rf "$tmp"
        ;;
    freiburg)
        f="$data/freiburg_course"
        head -n 40 "$f/sensor_data.dat" > /tmp/graphslam-fuzz-fb.$$
        seed_set freiburg full 00 /tmp/graphslam-fuzz-fb.$$ "$f/world.dat"
        seed_set freiburg no-world 00 /tmp/graphslam-fuzz-fb.$$
        rm -f /tmp/graphslam-fuzz-fb.$$
        ;;
    *) echo "seeds.sh: unknown target '$t'" >&2; exit 2 ;;
    esac
    printf '%-9s %3d seeds, %7d bytes\n' "$t" "$(ls "$corpus/$t" | wc -l)" "$(cat "$corpus/$t"/* | wc -c)"
done
