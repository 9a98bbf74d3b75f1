from ._graphslam import Problem as Problem
from ._graphslam import ReadError as ReadError
from ._graphslam import Result as Result
from ._graphslam import SolveError as SolveError
from ._graphslam import read as read
from ._graphslam import simulate as simulate

__all__ = ["Problem", "Result", "ReadError", "SolveError", "read", "simulate"]
