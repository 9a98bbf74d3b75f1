"""The Python API against the library's own figures and the CLI's output."""

import json

import numpy as np
import pytest

import graphslam
from conftest import cli, data, run


def test_lab1_solves_to_the_lab_figures_and_matches_the_cli(tmp_path):
    problem = graphslam.simulate("lab1", seed=1)
    assert (problem.num_poses, problem.num_landmarks, problem.num_factors) == (159, 10, 498)
    result = problem.solve(algorithm="lm")
    # Three iterations: the fourth would lower χ² by 6e-5 of 640 (predicted from the third's factor).
    assert result.converged and result.iterations == 3
    assert result.poses.shape == (159, 3) and result.poses.dtype == np.float64
    assert result.landmarks.shape == (10, 2)
    np.testing.assert_allclose(result.mae, (0.196975, 0.250593, 0.0221491), rtol=1e-5)
    # The same world through the CLI: the file written and read back gives the same numbers.
    path = tmp_path / "lab1.g2o"
    run(cli(), "simulate", "lab1", "--seed", "1", "--out", path)
    report = json.loads(run(cli(), "solve", path, "--init", "file", "--json").stdout)
    from_file = graphslam.read(path).solve()
    assert from_file.mae == pytest.approx(tuple(report["mae"]), abs=1e-12)
    assert from_file.chi2 == pytest.approx(report["chi2_final"], rel=1e-12)
    assert from_file.report["ate"] == pytest.approx(report["ate"], abs=1e-12)
    assert result.mae == pytest.approx(tuple(report["mae"]), abs=1e-9)


def test_trace_starts_at_the_initial_chi2_and_has_a_row_per_iteration():
    problem = graphslam.simulate("lab3", seed=1)
    result = problem.solve(algorithm="graphslam")
    assert not result.converged and result.iterations == 20
    assert len(result.trace) == result.iterations + 1
    assert result.trace[0]["chi2"] == pytest.approx(result.chi2_initial)
    assert result.trace[-1]["chi2"] == pytest.approx(result.chi2)
    assert result.chi2_initial == pytest.approx(problem.chi2())
    # Tuned motion noise makes lab3 converge (the lab's lesson).
    tuned = problem.solve(algorithm="graphslam", motion_noise=(0.05, 0.05, 0.01), max_iterations=50)
    assert tuned.converged and tuned.mae[0] < 0.5


def test_truth_and_initial_arrays():
    problem = graphslam.simulate("lab2", seed=3)
    truth = problem.truth_poses
    assert truth.shape == (problem.num_poses, 3) and not np.isnan(truth).any()
    assert problem.truth_landmarks.shape == (problem.num_landmarks, 2)
    assert problem.initial_poses.shape == truth.shape
    assert problem.times is None


def test_from_arrays_square_with_a_loop_and_a_landmark():
    # Four 2 m sides turning left by 90°, measured a little wrong, closed by a loop closure.
    odometry = np.array([[2.05, 0.0, np.pi / 2 + 0.03]] * 4)
    loops = np.array([[0, 4, 0.0, 0.0, 0.0]])
    sightings = np.array([[0, 7, np.hypot(1, 1), np.pi / 4], [2, 7, np.hypot(1, 1), np.pi / 4]])
    problem = graphslam.Problem.from_arrays(odometry, loops, sightings, loop_sigma=(0.01, 0.01, 0.001))
    assert (problem.num_poses, problem.num_landmarks, problem.num_factors) == (5, 1, 7)
    result = problem.solve()
    assert result.converged
    # The loop closure pulls the last pose back onto the first.
    np.testing.assert_allclose(result.poses[4, :2], result.poses[0, :2], atol=0.05)
    assert abs(np.hypot(*(result.landmarks[0] - (1.0, 1.0)))) < 0.2


def test_from_arrays_errors_name_the_row_and_field():
    with pytest.raises(ValueError, match=r"loop_closures row 0, field 'j': expected a whole number"):
        graphslam.Problem.from_arrays(np.zeros((3, 3)), loop_closures=[[0, 9, 0, 0, 0]])
    with pytest.raises(ValueError, match=r"odometry row 1, field 'dtheta': not a finite number"):
        graphslam.Problem.from_arrays([[1, 0, 0], [1, 0, np.nan]])
    with pytest.raises(ValueError, match=r"expected 3 columns"):
        graphslam.Problem.from_arrays(np.zeros((3, 2)))
    with pytest.raises(ValueError, match="unknown algorithm"):
        graphslam.simulate("lab1").solve(algorithm="newton")


def test_read_errors_carry_the_cli_text(tmp_path):
    bad = tmp_path / "bad.g2o"
    bad.write_text("VERTEX_SE2 0 0 0 0\nVERTEX_SE2 1 1.0 zero 0\nEDGE_SE2 0 1 1 0 0 1 0 0 1 0 1\n")
    with pytest.raises(graphslam.ReadError) as err:
        graphslam.read(bad)
    assert f"{bad}:2: field 'y'" in str(err.value)
    cli_err = run(cli(), "solve", bad, check=False)
    assert cli_err.returncode == 1 and str(err.value) in cli_err.stderr
    assert isinstance(err.value, ValueError)


def test_unanchored_part_raises_solve_error_with_the_cli_text(tmp_path):
    # Poses 2 and 3 are linked to each other but to nothing that holds the map.
    path = tmp_path / "split.g2o"
    vertices = "".join(f"VERTEX_SE2 {i} {i}.0 0 0\n" for i in range(4))
    edges = "EDGE_SE2 0 1 1 0 0 1 0 0 1 0 1\nEDGE_SE2 2 3 1 0 0 1 0 0 1 0 1\n"
    path.write_text(vertices + edges)
    with pytest.raises(graphslam.SolveError) as err:
        graphslam.read(path).solve()
    assert "is not connected to any fixed pose or prior" in str(err.value)
    cli_err = run(cli(), "solve", path, check=False)
    assert cli_err.returncode == 1 and str(err.value) in cli_err.stderr


def test_m3500_reaches_g2o_chi2():
    result = graphslam.read(data("g2o/M3500.g2o")).solve()
    assert result.converged
    assert result.chi2 == pytest.approx(137.913, abs=5e-3)


def test_robust_run_reports_weights_per_factor():
    problem = graphslam.simulate("lab1", seed=1)
    result = problem.solve(robust="auto")
    weights = result.weights
    assert weights.shape == (problem.num_factors,)
    assert ((weights >= 0) & (weights <= 1)).all()
    assert problem.solve().weights is None


def test_robust_solve_gives_rejected_sightings_the_clis_second_chance(tmp_path):
    # lab3 with 5 % wrong landmark ids: the CLI's robust solve moves rejected sightings to the landmark that
    # explains them (outliers.reassociated); the Python solve does the same by default, and not when asked.
    world, bad = tmp_path / "lab3.g2o", tmp_path / "lab3_bad.g2o"
    run(cli(), "simulate", "lab3", "--seed", "3", "--out", world)
    run(cli(), "corrupt", world, "--kind", "sightings", "--outliers", "0.05", "--seed", "3", "--out", bad)
    report = json.loads(run(cli(), "solve", bad, "--robust", "auto", "--json").stdout)
    moves = report["outliers"]["reassociated"]
    assert len(moves) > 0
    result = graphslam.read(bad).solve(robust="auto")
    assert [m["factor"] for m in result.report["outliers"]["reassociated"]] == [m["factor"] for m in moves]
    assert result.chi2 == pytest.approx(report["chi2_final"], rel=1e-9)
    assert result.mae == pytest.approx(tuple(report["mae"]), abs=1e-9)
    plain = graphslam.read(bad).solve(robust="auto", reassociate=False)
    assert plain.report["outliers"].get("reassociated", []) == []
    assert plain.chi2 != pytest.approx(result.chi2, rel=1e-6)


def test_plaza_has_times():
    problem = graphslam.read(data("plaza/Plaza1_DR.txt"))
    times = problem.times
    assert times.shape == (problem.num_poses,)
    assert (np.diff(times) > 0).all()
