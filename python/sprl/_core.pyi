"""Type stub of the compiled Rust module ``sprl._core`` (private; use ``sprl``)."""

from collections.abc import Sequence
from typing import Any, Literal, TypeAlias, final

import numpy as np
import numpy.typing as npt

_ArrayLike: TypeAlias = npt.ArrayLike
_F64: TypeAlias = npt.NDArray[np.float64]

ARE_RESIDUAL: float
FORMS: list[str]
SECOND_ORDER_FORMS: list[str]
LAYER_CUTOFF: float
MAX_EXACT_STEPS: float
MAX_SPLIT_GAIN: float
MAX_SINES: int
MAX_STEPS: float
RHO_STEP: float
RHO_TAUS: int
VERSION: str

@final
class Coefficient:
    """A matrix function of normalized time τ ∈ [0, 1], evaluated in Rust."""

    @staticmethod
    def constant(m: _ArrayLike) -> Coefficient: ...
    @staticmethod
    def polynomial(terms: _ArrayLike) -> Coefficient: ...
    @staticmethod
    def piecewise_cubic(breaks: _ArrayLike, coeffs: _ArrayLike) -> Coefficient: ...
    @staticmethod
    def from_spec(spec: tuple[Any, ...]) -> Coefficient: ...
    @property
    def kind(self) -> str: ...
    @property
    def shape(self) -> tuple[int, int]: ...
    @property
    def is_constant(self) -> bool: ...
    def spec(self) -> tuple[Any, ...]: ...
    def __call__(self, tau: _ArrayLike) -> _F64: ...

@final
class Rows:
    @staticmethod
    def _from_bytes(data: bytes) -> Rows: ...
    def __reduce__(self) -> tuple[object, tuple[bytes]]: ...
    t: _F64
    x: _F64
    u: _F64
    dxx: _F64
    ixx: _F64
    ixu: _F64
    ix: _F64
    iu: _F64
    jxx: _F64
    jxu: _F64
    jx: _F64
    ju: _F64
    j2xx: _F64
    j2xu: _F64
    j2x: _F64
    j2u: _F64
    estimator: str
    noise: _F64 | None
    ls_bias: float | None
    ramp: int | None
    integrator: str | None
    substeps: int | None
    spectral_radius: float | None
    states: int
    inputs: int
    def blocks(self) -> dict[str, _F64]: ...
    def select(self, start: int, stop: int) -> Rows: ...
    def reversed(self, horizon: float, within: float | None = None) -> Rows: ...
    def __len__(self) -> int: ...

@final
class PiResult:
    K: _F64
    P: _F64
    iterations: int
    history: _F64
    rank: int
    condition: float
    effective_tol: float
    k_std_error: _F64
    k_std_error_batch: _F64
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
    limited_by: Literal["noise", "excitation", "drift", "step", "disagreement", "misfit"]
    advice: str
    def __new__(
        cls,
        total: float,
        statistical: float,
        drift: float,
        halving: float,
        halving_noise: float,
        halving_fraction: float,
        embedded: float,
        embedded_noise: float,
        discretization: float,
        disagreement: float,
        limited_by: str,
    ) -> ErrorEstimate: ...
    def __reduce__(self) -> tuple[type[ErrorEstimate], tuple[float | str, ...]]: ...
    def __eq__(self, value: object, /) -> bool: ...
    def _repr_markdown_(self) -> str: ...
    def _repr_html_(self) -> str: ...

@final
class Learned:
    pi: PiResult
    estimate: ErrorEstimate
    rows: int
    window: float
    drift: bool
    pair: tuple[_F64, _F64] | None
    trials: list[tuple[int, float, bool, Literal["pi", "ce"], ErrorEstimate | None, str | None]]
    initial_gain: _F64
    initial_gain_source: Literal["given", "data"]
    method: Literal["pi", "ce"]
    alternatives: list[tuple[Literal["pi", "ce"], ErrorEstimate]]
    rates: tuple[_F64, _F64, _F64, _F64, float, float, int, float] | None

@final
class LearnOptions:
    """The learning policy's options, validated by the core (a keyword left out takes its default)."""

    def __new__(
        cls,
        *,
        tol: float | None = None,
        max_iter: int | None = None,
        rank_rtol: float | None = None,
        drift: bool | Literal["auto"] | None = None,
        max_error: float | None = None,
        window: float | None = None,
        max_window: float | None = None,
        row_margin: float | None = None,
        gain: Literal["pi", "ce", "auto"] | None = None,
    ) -> LearnOptions: ...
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
    def fits_policy_iteration(self, n: int, m: int, max_rows: int) -> bool: ...

@final
class ExactTrajectory:
    t: _F64
    x: _F64
    p: _F64
    u: _F64
    a: _F64
    b: _F64
    cost: float

@final
class Trajectory:
    t: _F64
    x: _F64
    u: _F64
    cost: float

_End: TypeAlias = tuple[_F64, _F64, _F64, _F64, _F64, _F64, _F64, _F64]

@final
class CompositeGains:
    def __new__(
        cls,
        ka: _ArrayLike,
        kb: _ArrayLike,
        ma: _ArrayLike,
        mb: _ArrayLike,
        ends: tuple[Sequence[_ArrayLike], Sequence[_ArrayLike]] | None = None,
    ) -> CompositeGains: ...
    @property
    def order(self) -> int: ...
    @property
    def ends(self) -> tuple[_End, _End] | None: ...
    def layer_split(self, horizon: float, x0: _ArrayLike, xt: _ArrayLike) -> tuple[_F64, _F64]: ...
    def switching_time(self, horizon: float, x0: _ArrayLike, xt: _ArrayLike) -> float: ...

_FormName: TypeAlias = Literal["additive", "feedback", "switching", "replanned"]

@final
class Controller:
    """The composite control law on ``[t0, t0 + T]`` (the one the simulator runs)."""

    def __new__(
        cls,
        gains: CompositeGains,
        form: _FormName,
        horizon: float,
        x0: _ArrayLike,
        xt: _ArrayLike,
        *,
        replan_every: int = 1,
        stop_before: float | None = None,
        sample_time: float | None = None,
        t0: float = 0.0,
    ) -> Controller: ...
    def __call__(self, t: float, x: _ArrayLike, sample: bool = True) -> _F64: ...
    def run_state(self) -> tuple[float, float, _F64, int, bool | None]: ...
    def set_run_state(self, next: float, last: float, b: _ArrayLike, samples: int, switched: bool | None) -> None: ...
    def predict(self, ts: _ArrayLike) -> tuple[_F64, _F64]: ...
    def reset(self) -> None: ...
    def x_a(self, t: float) -> _F64: ...
    def x_b(self, t: float) -> _F64: ...
    @property
    def a(self) -> _F64: ...
    @property
    def b(self) -> _F64: ...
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
    def x0(self) -> _F64: ...
    @property
    def xT(self) -> _F64: ...
    @property
    def form(self) -> _FormName: ...

@final
class Plant:
    def __new__(cls, a: Coefficient, b: Coefficient, horizon: float) -> Plant: ...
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
    def loop_spectral_radius(self, k: _ArrayLike, t0: float, t1: float) -> float: ...
    def collect(
        self,
        x0: _ArrayLike,
        t0: float,
        t1: float,
        *,
        interval: float,
        substeps: int,
        k0: _ArrayLike,
        frequencies: _ArrayLike,
        phases: _ArrayLike,
        amplitude: _ArrayLike,
        pair_only: bool = False,
    ) -> Rows: ...
    def collect_samples(
        self,
        x0: _ArrayLike,
        t0: float,
        t1: float,
        *,
        interval: float,
        substeps: int,
        k0: _ArrayLike,
        frequencies: _ArrayLike,
        phases: _ArrayLike,
        amplitude: _ArrayLike,
    ) -> tuple[_F64, _F64, _F64]: ...

@final
class LqProblem:
    def __new__(
        cls,
        a: Coefficient,
        b: Coefficient,
        q: Coefficient,
        r: Coefficient,
        horizon: float,
        x0: _ArrayLike,
        xt: _ArrayLike,
    ) -> LqProblem: ...
    @property
    def states(self) -> int: ...
    @property
    def inputs(self) -> int: ...
    @property
    def horizon(self) -> float: ...
    @property
    def x0(self) -> _F64: ...
    @property
    def xT(self) -> _F64: ...
    @property
    def coefficients(self) -> tuple[Coefficient, Coefficient, Coefficient, Coefficient]: ...
    @property
    def plant(self) -> Plant: ...
    def solve_dichotomy(
        self, pa_end: _ArrayLike, pb_start: _ArrayLike, grid: _ArrayLike, record_every: int
    ) -> ExactTrajectory: ...
    def endpoint_roots(self) -> tuple[_F64, _F64, _F64, _F64]: ...
    def solve_layered(
        self, pa_end: _ArrayLike, pb_start: _ArrayLike, ka: _ArrayLike, kb: _ArrayLike, record_every: int
    ) -> ExactTrajectory: ...
    def solve_constant(self, pa_end: _ArrayLike, pb_start: _ArrayLike, ts: _ArrayLike) -> ExactTrajectory: ...
    def end_coefficients(self, tau: float) -> _End: ...
    def exact_grid(self, ka: _ArrayLike, kb: _ArrayLike, *, step: float | None = None) -> _F64: ...
    def closed_loop_grid(
        self, gains: CompositeGains, form: _FormName = "feedback", *, step: float | None = None, points: int = 2001
    ) -> list[tuple[float, float, int, int]]: ...
    def simulate_composite(
        self,
        gains: CompositeGains,
        form: _FormName,
        *,
        step: float | None = None,
        points: int = 2001,
        replan_every: int = 1,
        stop_before: float | None = None,
    ) -> Trajectory: ...

def collect_function(
    f: Any,
    n: int,
    m: int,
    x0: _ArrayLike,
    t0: float,
    t1: float,
    *,
    interval: float,
    substeps: int,
    k0: _ArrayLike,
    frequencies: _ArrayLike,
    phases: _ArrayLike,
    amplitude: _ArrayLike,
) -> Rows: ...
def rows_from_samples(x: _ArrayLike, u: _ArrayLike, *, t0: float, h: float, per: int, estimator: str) -> Rows: ...
def learn_regulator(
    rows: Rows, q: _ArrayLike, r: _ArrayLike, k0: _ArrayLike | None, options: LearnOptions
) -> Learned: ...
def window_pair(rows: Rows, drift: bool) -> tuple[_F64, _F64] | None: ...
def policy_iteration(
    dxx: _ArrayLike,
    ixx: _ArrayLike,
    ixu: _ArrayLike,
    q: _ArrayLike,
    r: _ArrayLike,
    k0: _ArrayLike,
    *,
    tol: float,
    max_iter: int,
    rank_rtol: float,
) -> PiResult: ...
def require_excitation(ixx: _ArrayLike, ixu: _ArrayLike, n: int, m: int, *, rtol: float) -> int: ...
def frozen_pair(x: _ArrayLike, ix: _ArrayLike, iu: _ArrayLike) -> tuple[_F64, _F64] | None: ...
def solve_split(phi: _ArrayLike, psi: _ArrayLike, x0: _ArrayLike, xt: _ArrayLike) -> tuple[_F64, _F64]: ...
def layer_correction(
    end: Sequence[_ArrayLike], side: Literal["initial", "terminal"]
) -> tuple[_F64, _F64, _F64, _F64, _F64]: ...
def check_sampling(*, interval: float, substeps: int) -> None: ...
def unknowns(n: int, m: int) -> int: ...
def polish_care(
    a: _ArrayLike, b: _ArrayLike, q: _ArrayLike, r: _ArrayLike, p0: _ArrayLike
) -> tuple[_F64, _F64, float, float]: ...
