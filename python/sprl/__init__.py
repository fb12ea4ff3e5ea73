"""sprl: singular-perturbation reinforcement learning of fixed-endpoint
optimal control for linear time-varying systems.

``dx/dt = A(τ)x + B(τ)u`` on ``t ∈ [0, T]``, ``τ = t/T``, ``ε = 1/T``;
minimize ``½∫x'Qx + u'Ru dt`` with ``x(0) = x0``, ``x(T) = xT``.
"""

from .coefficients import DEFAULT_GRID, Coefficient, as_coefficient
from .composite import (FORMS, ClosedLoop, CompositeGains, Metrics, boundary_split, compare, simulate_composite,
                        switching_time)
from .errors import (AssumptionError, ConvergenceError, DivergenceError, ExcitationError, ExpressionError,
                     InternalError, InvalidArgumentError, InvalidProblemError, NoConvergenceError, NonFiniteError,
                     NotPositiveDefiniteError, ProblemFileError, ShapeError, SprlError)
from .exact import BVPReference, ExactSolution, solve_bvp_reference, solve_exact
from .expr import compile_expression
from .layers import Regulator, initial_regulator, lqr, regulator_from_matrices, terminal_regulator
from .learning import (Episode, LearnedRegulator, LearningOptions, LearningResult, estimate_pair, explore,
                       learn_from_recorded, learn_regulator, learn_regulators, rows_from_samples)
from .problem import Problem, ProblemFile, load_problem, paper_example, parse_problem
from .report import reproduce, solve_problem

__version__ = "0.1.0"

__all__ = [
    # problem
    "Problem", "ProblemFile", "load_problem", "parse_problem", "paper_example",
    "Coefficient", "as_coefficient", "DEFAULT_GRID", "compile_expression",
    # model-based
    "solve_exact", "solve_bvp_reference", "ExactSolution", "BVPReference",
    "Regulator", "initial_regulator", "terminal_regulator", "lqr", "regulator_from_matrices",
    "CompositeGains", "ClosedLoop", "Metrics", "FORMS", "boundary_split", "simulate_composite", "compare",
    "switching_time",
    # learning
    "LearningOptions", "Episode", "LearnedRegulator", "LearningResult", "explore", "learn_regulator",
    "learn_regulators", "learn_from_recorded", "rows_from_samples", "estimate_pair",
    # reports
    "solve_problem", "reproduce",
    # errors
    "SprlError", "InvalidProblemError", "ShapeError", "NonFiniteError", "InvalidArgumentError",
    "NotPositiveDefiniteError", "ExpressionError", "ProblemFileError", "AssumptionError", "ExcitationError",
    "ConvergenceError", "DivergenceError", "NoConvergenceError", "InternalError",
]
