"""evo's absolute pose error on graphslam's trajectory files equals graphslam's own ATE.

graphslam's ATE is the position RMSE after the best rigid alignment (rotation and translation, no scale);
``evo_ape tum REF EST --align`` is Umeyama's SE(3) alignment without scale, which on planar trajectories
(z = 0) is the same rotation about z and translation.
"""

import json
import pathlib
import shutil
import sys
import zipfile

import pytest

from conftest import cli, data, run


def evo_ape() -> str:
    exe = pathlib.Path(sys.executable).with_name("evo_ape")
    if exe.exists():
        return str(exe)
    found = shutil.which("evo_ape")
    if found is None:
        import os

        if os.environ.get("CI") == "true":
            pytest.fail("evo_ape is not installed (.ci/run installs it)")
        pytest.skip("skipping: evo_ape is not installed (pip install evo)")
    return found


CASES = {
    "lab1": None,
    "Plaza1": "plaza/Plaza1_DR.txt",
    "utias_mrclam1": "utias_mrclam1",
}


@pytest.mark.parametrize("name", list(CASES))
def test_evo_ape_reproduces_graphslam_ate(name, tmp_path):
    ape = evo_ape()
    if CASES[name] is None:
        source = tmp_path / "lab1.g2o"
        run(cli(), "simulate", "lab1", "--seed", "1", "--out", source)
    else:
        source = data(CASES[name])
    est, ref = tmp_path / "est.tum", tmp_path / "ref.tum"
    out = run(cli(), "solve", source, "--json", "--trajectory", est, "--truth-trajectory", ref)
    ate = json.loads(out.stdout)["ate"]
    results = tmp_path / "ape.zip"
    run(ape, "tum", ref, est, "--align", "--save_results", results, "--no_warnings")
    with zipfile.ZipFile(results) as z:
        stats = json.loads(z.read("stats.json"))
    print(f"{name}: evo_ape rmse {stats['rmse']!r}, graphslam ATE {ate!r}")
    assert stats["rmse"] == pytest.approx(ate, abs=1e-6)
