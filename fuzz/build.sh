#!/usr/bin/env bash
# Build the fuzz targets (libFuzzer through the libfuzzer-sys crate, coverage via stable rustc `-C` options; no
# nightly, no cargo-fuzz). Installs the C++ compiler libFuzzer needs when it is missing. Idempotent.
# Usage: fuzz/build.sh [TARGET...]   (default: all)
set -euo pipefail
here="$(cd "$(dirname "$0")" && pwd)"
if ! command -v c++ >/dev/null 2>&1; then
    echo "build.sh: installing g++ (libFuzzer is C++)" >&2
    (apt-get update -qq && apt-get install -y -qq g++) >&2
fi
bins=()
for t in "$@"; do bins+=(--bin "$t"); done
[ ${#bins[@]} -gt 0 ] || bins=(--bins)
cd "$here"
RUSTC_WRAPPER="$here/rustc-sancov.sh" nice -n 19 cargo build --release --quiet "${bins[@]}"
