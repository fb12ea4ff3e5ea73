"""Type stub of the compiled Rust module ``sprl._core`` (private; use ``sprl``)."""

from typing import Any, final

import numpy as np
import numpy.typing as npt

ArrayLike = npt.ArrayLike
F64 = npt.NDArray[np.float64]

DEFAULT_RANK_RTOL: float
LAYER_CUTOFF: float
MAX_SPLIT_GAIN: float
VERSION: str

@final
class Coefficient:
    """A matrix function of normalized time τ ∈ [0, 1], evaluated in Rust."""

    @staticmethod
    def constant(m: ArrayLike) -> Coefficient: ...
    @staticmethod
    def polynomial(terms: ArrayLike) -> Coefficient: ...
    @staticmethod
    def piecewise_cubic(breaks: ArrayLike, coeffs: ArrayLike) -> Coefficient: ...
    @staticmethod
    def from_spec(spec: tuple[Any, ...]) -> Coefficient: ...
    @property
    def kind(self) -> str: ...
    @property
    def shape(self) -> tuple[int, int]: ...
    @property
    def is_constant(self) -> bool: ...
    def spec(self) -> tuple[Any, ...]: ...
    def __call__(self, tau: ArrayLike) -> F64: ...

@final
class Rows:
    t: F64
    x: F64
    u: F64
    dxx: F64
    ixx: F64
    ixu: F64
    ix: F64
    iu: F64

@final
class PiResult:
    K: F64
    P: F64
    iterations: int
    history: F64
    rank: int
    condition: float
    effective_tol: float

@final
class ExactTrajectory:
    t: F64
    x: F64
    p: F64
    u: F64
    a: F64
    b: F64
    cost: float

@final
class Trajectory:
    t: F64
    x: F64
    u: F64
    cost: float

@final
class CompositeGains:
    def __init__(self, ka: ArrayLike, kb: ArrayLike, ma: ArrayLike, mb: ArrayLike) -> None: ...
    def layer_split(self, horizon: float, x0: ArrayLike, xt: ArrayLike) -> tuple[F64, F64]: ...
    def switching_time(self, horizon: float, x0: ArrayLike, xt: ArrayLike) -> float: ...

@final
class LqProblem:
    def __init__(self, a: Coefficient, b: Coefficient, q: Coefficient, r: Coefficient, horizon: float,
                 x0: ArrayLike, xt: ArrayLike) -> None: ...
    @property
    def states(self) -> int: ...
    @property
    def inputs(self) -> int: ...
    @property
    def horizon(self) -> float: ...
    @property
    def x0(self) -> F64: ...
    @property
    def xT(self) -> F64: ...
    @property
    def coefficients(self) -> tuple[Coefficient, Coefficient, Coefficient, Coefficient]: ...
    def collect(self, x0: ArrayLike, t0: float, t1: float, *, interval: float, substeps: int, k0: ArrayLike,
                frequencies: ArrayLike, phases: ArrayLike, amplitude: ArrayLike) -> Rows: ...
    def solve_dichotomy(self, pa_end: ArrayLike, pb_start: ArrayLike, grid: ArrayLike,
                        record_every: int) -> ExactTrajectory: ...
    def simulate_composite(self, gains: CompositeGains, form: str, *, h: float, steps: int, record_every: int,
                           replan_every: int = 1, stop_before: float | None = None) -> Trajectory: ...

def rows_from_parts(t: ArrayLike, x: ArrayLike, u: ArrayLike, ixx: ArrayLike, ixu: ArrayLike, ix: ArrayLike,
                    iu: ArrayLike, *, reverse_horizon: float | None = None) -> Rows: ...
def policy_iteration(dxx: ArrayLike, ixx: ArrayLike, ixu: ArrayLike, q: ArrayLike, r: ArrayLike, k0: ArrayLike, *,
                     tol: float, max_iter: int, rank_rtol: float) -> PiResult: ...
def excitation_rank(ixx: ArrayLike, ixu: ArrayLike, n: int, m: int, *, rtol: float) -> tuple[int, F64]: ...
def require_excitation(ixx: ArrayLike, ixu: ArrayLike, n: int, m: int, *, rtol: float) -> int: ...
def frozen_pair(x: ArrayLike, ix: ArrayLike, iu: ArrayLike) -> tuple[F64, F64] | None: ...
def solve_split(phi: ArrayLike, psi: ArrayLike, x0: ArrayLike, xt: ArrayLike) -> tuple[F64, F64]: ...
def check_learning_options(*, interval: float, substeps: int, tol: float, max_iter: int, rank_rtol: float) -> None: ...
def unknowns(n: int, m: int) -> int: ...
