"""Shared helpers: where the CLI binary and the data sets are."""

import os
import pathlib
import subprocess

import pytest

REPO = pathlib.Path(__file__).resolve().parents[2]


def cli() -> pathlib.Path:
    """The graphslam binary the Rust test harness built (GRAPHSLAM_BIN), else target/release."""
    path = pathlib.Path(os.environ.get("GRAPHSLAM_BIN", REPO / "target" / "release" / "graphslam"))
    if not path.exists():
        if os.environ.get("CI") == "true":
            pytest.fail(f"no graphslam binary at {path}")
        pytest.skip(f"skipping: no graphslam binary at {path} (cargo build --release)")
    return path


def data(relative: str) -> pathlib.Path:
    """A shared data set: GRAPHSLAM_DATA or ../shared/datasets beside the checkout; missing data fail
    under CI=true and skip otherwise, as in the Rust tests."""
    root = pathlib.Path(os.environ.get("GRAPHSLAM_DATA", REPO.parent / "shared" / "datasets"))
    path = root / relative
    if not path.exists():
        if os.environ.get("CI") == "true":
            pytest.fail(f"data set missing under CI: {path}")
        pytest.skip(f"skipping: data set missing: {path}")
    return path


def run(*args, check=True) -> subprocess.CompletedProcess:
    return subprocess.run([str(a) for a in args], capture_output=True, text=True, check=check)
