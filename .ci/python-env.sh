#!/usr/bin/env bash
# What the Python and viewer tests need (tests/python.rs, tests/viewer.rs): Chromium from Debian's packages,
# and a virtual environment in target/venv with maturin, pytest, numpy and evo, into which the package in
# ./python is built and installed. The package's Rust build shares target/ with the main build.
set -euo pipefail
cd "$(dirname "$0")/.."
if ! command -v chromium >/dev/null 2>&1; then
  apt-get update -q
  DEBIAN_FRONTEND=noninteractive apt-get install -y -q chromium
fi
[ -x target/venv/bin/python ] || python3 -m venv target/venv
pip=(target/venv/bin/pip -q --disable-pip-version-check)
"${pip[@]}" install maturin pytest numpy evo
CARGO_TARGET_DIR="$PWD/target" "${pip[@]}" install ./python
target/venv/bin/python -c 'import graphslam; print("python package:", graphslam.__file__)'
