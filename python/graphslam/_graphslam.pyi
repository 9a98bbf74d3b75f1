"""Type stubs of graphslam's compiled module (the Rust library through pyo3)."""

from os import PathLike
from typing import Any, Optional, Sequence, Tuple, Union

import numpy as np
import numpy.typing as npt

_Path = Union[str, PathLike[str]]
_Array = npt.ArrayLike

class ReadError(ValueError):
    """A file could not be read: the message names the file, line and field (as the CLI prints it)."""

class SolveError(RuntimeError):
    """The problem could not be solved: a variable nothing constrains, a numerical breakdown."""

class Problem:
    """A factor graph with its initial estimate and, where known, ground truth."""

    @staticmethod
    def from_arrays(
        odometry: _Array,
        loop_closures: Optional[_Array] = None,
        sightings: Optional[_Array] = None,
        odometry_sigma: Tuple[float, float, float] = (0.05, 0.05, 0.01),
        loop_sigma: Optional[Tuple[float, float, float]] = None,
        sighting_sigma: Tuple[float, float] = (0.1, 0.05),
    ) -> Problem:
        """Build a problem without a file.

        odometry: ``(n - 1, 3)`` rows ``dx, dy, dtheta``: the motion from pose k to pose k + 1 in pose k's
        frame (n poses; pose 0 at the origin is held). loop_closures: ``(m, 5)`` rows ``i, j, dx, dy,
        dtheta``: pose j seen from pose i. sightings: ``(s, 4)`` rows ``pose, landmark, range, bearing``
        (landmark ids are any whole numbers). Sigmas are standard deviations (m, m, rad; m, rad);
        loop_sigma defaults to odometry_sigma. Initial poses compose the odometry, landmarks come from
        their first sighting. A bad entry raises ValueError naming the array, row and field.
        """
    @property
    def name(self) -> str: ...
    @property
    def num_poses(self) -> int: ...
    @property
    def num_landmarks(self) -> int: ...
    @property
    def num_factors(self) -> int: ...
    @property
    def initial_poses(self) -> npt.NDArray[np.float64]:
        """``(num_poses, 3)``: x, y, theta of the initial estimate."""
    @property
    def initial_landmarks(self) -> npt.NDArray[np.float64]:
        """``(num_landmarks, 2)``: x, y of the initial estimate."""
    @property
    def truth_poses(self) -> Optional[npt.NDArray[np.float64]]:
        """``(num_poses, 3)`` true poses (NaN rows where unknown), None without ground truth."""
    @property
    def truth_landmarks(self) -> Optional[npt.NDArray[np.float64]]:
        """``(num_landmarks, 2)`` true landmarks (NaN rows where unknown), None without them."""
    @property
    def times(self) -> Optional[npt.NDArray[np.float64]]:
        """Each pose's time (s) where the data carry one (Plaza, UTIAS), else None."""
    def chi2(self) -> float:
        """χ² of the initial estimate (no robust kernels)."""
    def solve(
        self,
        algorithm: str = "lm",
        robust: Union[None, str, Sequence[str]] = None,
        max_iterations: Optional[int] = None,
        tolerance: Optional[float] = None,
        relative_decrease: Optional[float] = None,
        linear_solver: Optional[str] = None,
        init: str = "file",
        refine: bool = False,
        motion_noise: Optional[Sequence[float]] = None,
        measurement_noise: Optional[Sequence[float]] = None,
        reassociate: bool = True,
    ) -> Result:
        """Solve from the initial estimate, as ``graphslam solve`` does with the same flags.

        algorithm: "lm" (Levenberg-Marquardt), "gn" (Gauss-Newton), "dogleg" or "graphslam" (Thrun's
        reduce/solve/recover with the lab's stopping rule). robust: a rule or a list of rules as the CLI's
        ``--robust`` ("auto", "gnc", "loops:dcs:1", "all:huber:1.345", ...). max_iterations: 100 (20 for
        graphslam) by default. tolerance: the lab's state-change test. linear_solver: "cholesky" or "schur".
        init: "file" (the problem's own estimate; the default here), "auto" (the CLI's default: chordal
        where the graph has loop closures or landmarks seen by range and bearing or as points, no robust
        kernel is given and it lowers chi2; Victoria Park from "file" stops in a local minimum, chi2
        503458, from "auto" it reaches 6184), "odometry", "spanning-tree" or "chordal". refine: with robust, solve again without kernels.
        motion_noise (σx, σy, σθ) and measurement_noise (σr, σb) override a lab problem's noise.
        reassociate: after a robust solve, give rejected sightings a second chance at another landmark, as the
        CLI does unless ``--no-reassociate`` (the moves are in the report's ``outliers.reassociated``).
        The GIL is released while solving. Raises SolveError when the problem cannot be solved.
        """
    def write(self, path: _Path) -> None:
        """Write the problem as g2o (TORO for ``.graph``) with its initial estimate."""

class Result:
    """A solved problem."""

    @property
    def poses(self) -> npt.NDArray[np.float64]:
        """``(num_poses, 3)``: x, y, theta of the solution."""
    @property
    def landmarks(self) -> npt.NDArray[np.float64]:
        """``(num_landmarks, 2)``: x, y of the solution."""
    @property
    def biases(self) -> npt.NDArray[np.float64]:
        """Estimated sensor biases (range offsets and scales), in the problem's order."""
    @property
    def chi2(self) -> float:
        """Final χ² = Σ eᵀΩe (with robust kernels, Σ ρ(eᵀΩe))."""
    @property
    def chi2_initial(self) -> float: ...
    @property
    def iterations(self) -> int: ...
    @property
    def converged(self) -> bool: ...
    @property
    def stop_reason(self) -> str: ...
    @property
    def seconds_optimize(self) -> float:
        """Solver time (s): the CLI's ``seconds_optimize``."""
    @property
    def trace(self) -> list[dict[str, Any]]:
        """One dict per iteration (0: the initial estimate): iteration, chi2, step_max, step_norm, lambda
        (LM) or radius (dogleg), rejected, seconds, pass."""
    @property
    def report(self) -> dict[str, Any]:
        """Everything ``graphslam solve --json`` prints, as a dict."""
    @property
    def mae(self) -> Optional[Tuple[float, float, float]]:
        """Mean absolute error of x, y (m) and theta (rad) against the ground truth; None without it."""
    @property
    def mean_error(self) -> Optional[Tuple[float, float, float]]: ...
    @property
    def ate(self) -> Optional[float]:
        """Position RMSE after the best rigid alignment (m); None without ground truth."""
    @property
    def weights(self) -> Optional[npt.NDArray[np.float64]]:
        """Each factor's final robust weight; None without robust estimation."""
    def write_trajectory(self, path: _Path) -> None:
        """Write the solved trajectory as ``.tum``, ``.kitti`` or ``.csv`` (stamped as the CLI's
        ``--trajectory``)."""

def read(
    path: _Path,
    format: str = "auto",
    skip_unknown: bool = False,
    range_bias: str = "none",
    odometry_noise: Optional[Sequence[float]] = None,
    range_sigma: Optional[float] = None,
    bearing_sigma: Optional[float] = None,
    range_scale: Optional[float] = None,
    estimate_range_scale: bool = False,
    noise_format: Optional[str] = None,
) -> Problem:
    """Read a graph file (g2o, TORO, GTSAM text) or a data set (Plaza, UTIAS, Freiburg: a file of the set
    or its folder). format: "auto" (by folder, name, extension, first tag) or one of g2o, toro, gtsam,
    plaza, utias, freiburg. noise_format: the layout of EDGE2/ODOMETRY noise numbers ("toro", "graph",
    "g2o", "cov" or "auto", GTSAM's guess; None: the reader's own). The other arguments are the CLI's
    reader flags. Raises ReadError naming the
    file, line and field."""

def simulate(world: str, seed: int = 1, poses: Optional[int] = None) -> Problem:
    """A simulated world with ground truth: "lab1", "lab2", "lab3" (the lab's worlds) or "manhattan"
    (an Olson-style grid-walk pose graph of ``poses`` poses). The same seed gives the same problem."""
