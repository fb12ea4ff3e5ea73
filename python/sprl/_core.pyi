"""Type stub of the compiled Rust module ``sprl._core`` (private; use ``sprl``)."""

from typing import Any, Sequence

import numpy as np
import numpy.typing as npt

ArrayLike = npt.ArrayLike
CoefficientSpec = tuple[Any, ...]  # ("constant", M) | ("polynomial", C[k,r,c]) | ("piecewise_cubic", breaks, C[4,p,r,c])

DEFAULT_RANK_RTOL: float

def collect(a: CoefficientSpec, b: CoefficientSpec, horizon: float, x0: ArrayLike, t0: float, t1: float,
            interval: float, substeps: int, k0: ArrayLike, frequencies: ArrayLike, phases: ArrayLike,
            amplitude: ArrayLike) -> dict[str, np.ndarray]: ...
def rows_from_parts(t: ArrayLike, x: ArrayLike, u: ArrayLike, ixx: ArrayLike, ixu: ArrayLike, ix: ArrayLike,
                    iu: ArrayLike) -> dict[str, np.ndarray]: ...
def reverse_rows(t: ArrayLike, x: ArrayLike, u: ArrayLike, ixx: ArrayLike, ixu: ArrayLike, ix: ArrayLike,
                 iu: ArrayLike, horizon: float) -> dict[str, np.ndarray]: ...
def policy_iteration(dxx: ArrayLike, ixx: ArrayLike, ixu: ArrayLike, q: ArrayLike, r: ArrayLike, k0: ArrayLike, *,
                     tol: float, max_iter: int, rank_rtol: float) -> dict[str, Any]: ...
def excitation_rank(ixx: ArrayLike, ixu: ArrayLike, n: int, m: int, *, rtol: float) -> tuple[int, np.ndarray]: ...
def frozen_pair(x: ArrayLike, ix: ArrayLike, iu: ArrayLike) -> tuple[np.ndarray, np.ndarray] | None: ...
def simulate_feedback(a: CoefficientSpec, b: CoefficientSpec, q: CoefficientSpec, r: CoefficientSpec,
                      horizon: float, gain: ArrayLike,
                      layers: Sequence[tuple[ArrayLike, ArrayLike, ArrayLike, bool]], x0: ArrayLike, t0: float,
                      h: float, steps: int, record_every: int) -> dict[str, Any]: ...
def evaluate_coefficient(spec: CoefficientSpec, tau: ArrayLike) -> np.ndarray: ...
def solve_dichotomy(a: CoefficientSpec, b: CoefficientSpec, q: CoefficientSpec, r: CoefficientSpec, horizon: float,
                    pa_end: ArrayLike, pb_start: ArrayLike, x0: ArrayLike, xt: ArrayLike, grid: ArrayLike,
                    record_every: int) -> dict[str, Any]: ...
