#!/usr/bin/env bash
# lab3 with its default (wrong) motion noise plus --estimate-noise, seeds FIRST..LAST (default 1..20), beside
# the hand-tuned run: prints the markdown table of docs/LAB.md ("Noise that tunes itself").
set -euo pipefail
cd "$(dirname "$0")/.."
cargo run --release --quiet --example lab3_estimate_noise -- "${1:-1}" "${2:-20}"
