"""2D GraphSLAM from Python: the graphslam Rust library's readers, lab worlds and solvers.

>>> import graphslam
>>> problem = graphslam.simulate("lab1", seed=1)
>>> result = problem.solve(algorithm="lm")
>>> result.converged, result.mae          # doctest: +SKIP
(True, (0.197..., 0.250..., 0.0221...))

``read`` and ``simulate`` give a :class:`Problem`; ``Problem.from_arrays`` builds one from numpy arrays;
``Problem.solve`` returns a :class:`Result` whose ``poses`` and ``landmarks`` are numpy arrays. A file that
cannot be read raises :class:`ReadError` (a ``ValueError``) with the file, line and field in its message,
as the command line prints it; a problem that cannot be solved raises :class:`SolveError`.
"""

from ._graphslam import Problem, ReadError, Result, SolveError, read, simulate

__all__ = ["Problem", "Result", "ReadError", "SolveError", "read", "simulate"]
