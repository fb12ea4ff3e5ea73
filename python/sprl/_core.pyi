"""Type stub of the compiled Rust module ``sprl._core`` (private; use ``sprl``)."""

from typing import Any, Literal, final

import numpy as np
import numpy.typing as npt

ArrayLike = npt.ArrayLike
F64 = npt.NDArray[np.float64]

FORMS: list[str]
LAYER_CUTOFF: float
MAX_SPLIT_GAIN: float
MAX_SINES: int
MAX_STEPS: float
RHO_STEP: float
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
    jxx: F64
    jxu: F64
    jx: F64
    ju: F64
    j2xx: F64
    j2xu: F64
    j2x: F64
    j2u: F64
    estimator: str
    noise: F64 | None
    ls_bias: float | None
    ramp: int | None
    integrator: str | None
    substeps: int | None
    spectral_radius: float | None
    states: int
    inputs: int
    def blocks(self) -> dict[str, F64]: ...
    def select(self, start: int, stop: int) -> Rows: ...
    def reversed(self, horizon: float) -> Rows: ...
    def __len__(self) -> int: ...

@final
class PiResult:
    K: F64
    P: F64
    iterations: int
    history: F64
    rank: int
    condition: float
    effective_tol: float
    k_std_error: F64
    k_std_error_batch: F64
    relative_residual: float

@final
class ErrorEstimate:
    total: float
    statistical: float
    drift: float
    halving: float
    halving_noise: float
    halving_fraction: float
    embedded: float
    embedded_noise: float
    discretization: float
    disagreement: float
    limited_by: Literal["noise", "excitation", "drift", "step", "disagreement"]
    advice: str

@final
class Learned:
    pi: PiResult
    estimate: ErrorEstimate
    rows: int
    window: float
    drift: bool
    pair: tuple[F64, F64] | None
    trials: list[tuple[int, float, bool, Literal["pi", "ce"], ErrorEstimate | None, str | None]]
    initial_gain: F64
    initial_gain_source: Literal["given", "data"]
    method: Literal["pi", "ce"]
    alternatives: list[tuple[Literal["pi", "ce"], ErrorEstimate]]

@final
class LearnOptions:
    """The learning policy's options, validated by the core (a keyword left out takes its default)."""

    def __init__(self, *, tol: float | None = None, max_iter: int | None = None, rank_rtol: float | None = None,
                 drift: bool | Literal["auto"] | None = None, max_error: float | None = None,
                 window: float | None = None, max_window: float | None = None, row_margin: float | None = None,
                 gain: Literal["pi", "ce", "auto"] | None = None) -> None: ...
    @property
    def tol(self) -> float: ...
    @property
    def max_iter(self) -> int: ...
    @property
    def rank_rtol(self) -> float: ...
    @property
    def drift(self) -> bool | Literal["auto"]: ...
    @property
    def max_error(self) -> float: ...
    @property
    def window(self) -> float | None: ...
    @property
    def max_window(self) -> float | None: ...
    @property
    def row_margin(self) -> float: ...
    @property
    def gain(self) -> Literal["pi", "ce", "auto"]: ...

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

FormName = Literal["additive", "feedback", "switching", "replanned"]

@final
class Controller:
    """The composite control law on ``[t0, t0 + T]`` (the one the simulator runs)."""

    def __init__(self, gains: CompositeGains, form: FormName, horizon: float, x0: ArrayLike, xt: ArrayLike, *,
                 replan_every: int = 1, stop_before: float | None = None, sample_time: float | None = None,
                 t0: float = 0.0) -> None: ...
    def __call__(self, t: float, x: ArrayLike, sample: bool = True) -> F64: ...
    def reset(self) -> None: ...
    def x_a(self, t: float) -> F64: ...
    def x_b(self, t: float) -> F64: ...
    @property
    def a(self) -> F64: ...
    @property
    def b(self) -> F64: ...
    @property
    def switching_time(self) -> float | None: ...
    @property
    def stop_before(self) -> float: ...
    @property
    def sample_time(self) -> float: ...
    @property
    def t0(self) -> float: ...
    @property
    def horizon(self) -> float: ...
    @property
    def x0(self) -> F64: ...
    @property
    def xT(self) -> F64: ...
    @property
    def form(self) -> FormName: ...

@final
class Plant:
    def __init__(self, a: Coefficient, b: Coefficient, horizon: float) -> None: ...
    @property
    def states(self) -> int: ...
    @property
    def inputs(self) -> int: ...
    @property
    def horizon(self) -> float: ...
    @property
    def coefficients(self) -> tuple[Coefficient, Coefficient]: ...
    @property
    def is_time_invariant(self) -> bool: ...
    def loop_spectral_radius(self, k: ArrayLike, t0: float, t1: float) -> float: ...
    def collect(self, x0: ArrayLike, t0: float, t1: float, *, interval: float, substeps: int, k0: ArrayLike,
                frequencies: ArrayLike, phases: ArrayLike, amplitude: ArrayLike) -> Rows: ...
    def collect_samples(self, x0: ArrayLike, t0: float, t1: float, *, interval: float, substeps: int,
                        k0: ArrayLike, frequencies: ArrayLike, phases: ArrayLike,
                        amplitude: ArrayLike) -> tuple[F64, F64, F64]: ...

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
    @property
    def plant(self) -> Plant: ...
    def solve_dichotomy(self, pa_end: ArrayLike, pb_start: ArrayLike, grid: ArrayLike,
                        record_every: int) -> ExactTrajectory: ...
    def closed_loop_grid(self, gains: CompositeGains, *, step: float | None = None,
                         points: int = 2001) -> list[tuple[float, float, int, int]]: ...
    def simulate_composite(self, gains: CompositeGains, form: FormName, *, step: float | None = None,
                           points: int = 2001, replan_every: int = 1, stop_before: float | None = None) -> Trajectory: ...

def collect_function(f: Any, n: int, m: int, x0: ArrayLike, t0: float, t1: float, *, interval: float,
                     substeps: int, k0: ArrayLike, frequencies: ArrayLike, phases: ArrayLike,
                     amplitude: ArrayLike) -> Rows: ...
def rows_from_samples(x: ArrayLike, u: ArrayLike, *, t0: float, h: float, per: int, estimator: str) -> Rows: ...
def learn_regulator(rows: Rows, q: ArrayLike, r: ArrayLike, k0: ArrayLike | None, options: LearnOptions) -> Learned: ...
def window_pair(rows: Rows, drift: bool) -> tuple[F64, F64] | None: ...
def policy_iteration(dxx: ArrayLike, ixx: ArrayLike, ixu: ArrayLike, q: ArrayLike, r: ArrayLike, k0: ArrayLike, *,
                     tol: float, max_iter: int, rank_rtol: float) -> PiResult: ...
def require_excitation(ixx: ArrayLike, ixu: ArrayLike, n: int, m: int, *, rtol: float) -> int: ...
def frozen_pair(x: ArrayLike, ix: ArrayLike, iu: ArrayLike) -> tuple[F64, F64] | None: ...
def solve_split(phi: ArrayLike, psi: ArrayLike, x0: ArrayLike, xt: ArrayLike) -> tuple[F64, F64]: ...
def check_sampling(*, interval: float, substeps: int) -> None: ...
def unknowns(n: int, m: int) -> int: ...
