"""sprl: singular-perturbation reinforcement learning of fixed-endpoint
optimal control for linear time-varying systems.

``dx/dt = A(τ)x + B(τ)u`` on ``t ∈ [0, T]``, ``τ = t/T``, ``ε = 1/T``;
minimize ``½∫x'Qx + u'Ru dt`` with ``x(0) = x0``, ``x(T) = xT``.
"""

from importlib.metadata import PackageNotFoundError, version

from .coefficients import DEFAULT_GRID, Coefficient, as_coefficient
from .composite import (
    FORMS,
    Additive,
    ClosedLoop,
    CompositeGains,
    Controller,
    Feedback,
    Form,
    Metrics,
    Replanned,
    Switching,
    as_form,
    boundary_split,
    compare,
    simulate_composite,
    switching_time,
)
from .errors import (
    AccuracyError,
    AssumptionError,
    ConvergenceError,
    DivergenceError,
    ExcitationError,
    ExpressionError,
    InternalError,
    InvalidArgumentError,
    InvalidProblemError,
    NoConvergenceError,
    NonFiniteError,
    NotPositiveDefiniteError,
    OutOfMemoryError,
    ProblemFileError,
    ShapeError,
    SprlError,
)
from .exact import BVPReference, ExactSolution, solve_bvp_reference, solve_exact
from .expr import compile_expression
from .layers import (
    EndCoefficients,
    LayerCorrection,
    Regulator,
    initial_regulator,
    layer_correction,
    regulator_from_matrices,
    terminal_regulator,
)
from .learning import (
    Episode,
    ErrorEstimate,
    LearnedRegulator,
    LearningOptions,
    LearningResult,
    PairRates,
    WindowTrial,
    estimate_pair,
    explore,
    learn_from_recorded,
    learn_regulator,
    learn_regulators,
    learn_regulators_from_recorded,
    rows_from_samples,
)
from .pipeline import Run, run_problem
from .plant import Plant
from .problem import Problem, paper_example
from .problem_file import ProblemFile, load_problem, parse_problem
from .reproduction import reproduce
from .riccati import lqr
from .saved import load, save
from .summary import solve_problem
from .sweep import Study, SweepResult, load_study, sweep

try:
    __version__ = version("sprl")
except PackageNotFoundError:  # pragma: no cover - running from a source tree without metadata
    from ._core import VERSION as __version__  # noqa: F401

__all__ = [
    # problem
    "Problem",
    "ProblemFile",
    "load_problem",
    "parse_problem",
    "paper_example",
    "Coefficient",
    "as_coefficient",
    "DEFAULT_GRID",
    "compile_expression",
    # model-based
    "solve_exact",
    "solve_bvp_reference",
    "ExactSolution",
    "BVPReference",
    "lqr",
    "Regulator",
    "initial_regulator",
    "terminal_regulator",
    "regulator_from_matrices",
    "EndCoefficients",
    "LayerCorrection",
    "layer_correction",
    "CompositeGains",
    "Controller",
    "ClosedLoop",
    "Plant",
    "Metrics",
    "Form",
    "Additive",
    "Feedback",
    "Switching",
    "Replanned",
    "FORMS",
    "as_form",
    "boundary_split",
    "simulate_composite",
    "compare",
    "switching_time",
    "save",
    "load",
    # learning
    "LearningOptions",
    "Episode",
    "ErrorEstimate",
    "WindowTrial",
    "LearnedRegulator",
    "LearningResult",
    "PairRates",
    "explore",
    "learn_regulator",
    "learn_regulators",
    "learn_from_recorded",
    "learn_regulators_from_recorded",
    "rows_from_samples",
    "estimate_pair",
    # reports
    "solve_problem",
    "run_problem",
    "Run",
    "reproduce",
    "sweep",
    "load_study",
    "Study",
    "SweepResult",
    # errors
    "SprlError",
    "InvalidProblemError",
    "ShapeError",
    "NonFiniteError",
    "InvalidArgumentError",
    "NotPositiveDefiniteError",
    "ExpressionError",
    "ProblemFileError",
    "AssumptionError",
    "ExcitationError",
    "ConvergenceError",
    "DivergenceError",
    "NoConvergenceError",
    "AccuracyError",
    "OutOfMemoryError",
    "InternalError",
]
