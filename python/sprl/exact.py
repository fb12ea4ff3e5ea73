"""The exact optimum of the fixed-endpoint problem.

Two independent solvers:

* :func:`solve_exact`, the **Riccati dichotomy** (decoupling). ``P_a`` solves
  ``-dP/dt = A'P + PA - PSP + Q`` backward from T (from the stabilizing ARE
  root at τ = 1), ``P_b`` the same equation forward from 0 (from the
  anti-stabilizing root at τ = 0); both directions are stable. With
  ``x = x_a + x_b``, ``p = P_a x_a + P_b x_b``, ``x_a' = (A - SP_a) x_a`` decays
  forward and ``x_b' = (A - SP_b) x_b`` decays backward, so the endpoint
  conditions form the well-conditioned 2n × 2n system
  ``[[I, Ψ], [Φ, I]] [x_a(0); x_b(T)] = [x0; xT]`` for any T.
* :func:`solve_bvp_reference`, :func:`scipy.integrate.solve_bvp` on the
  Hamiltonian system ``[x; p]' = [[A, -S], [-Q, -A']] [x; p]`` (the paper's bvp4c).

The cost uses ``d(p'x)/dt = -(x'Qx + u'Ru)``, so ``J = ½(p(0)'x0 - p(T)'xT)``.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from . import _core, plotting
from ._arrays import as_number
from .errors import ConvergenceError, InvalidArgumentError, NonFiniteError
from .problem import Problem

__all__ = ["ExactSolution", "BVPReference", "solve_exact", "solve_bvp_reference"]


@dataclass(frozen=True, eq=False)
class ExactSolution:
    """The exact optimal trajectory on a uniform grid.

    Attributes
    ----------
    t : ndarray, shape (k,)
    x, p : ndarray, shape (k, n)
    u : ndarray, shape (k, m)
    cost : float
        ``J = ½∫ x'Qx + u'Ru dt``.
    terminal_error : float
        ``|x(T) - xT|`` of the computed trajectory (solver accuracy).
    layer_start : ndarray, shape (2, n)
        ``x_a(0)`` and ``x_b(T)``.
    """

    t: np.ndarray
    x: np.ndarray
    p: np.ndarray
    u: np.ndarray
    cost: float
    terminal_error: float
    layer_start: np.ndarray
    _dense: Any = field(repr=False)

    def at(self, t: Any) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(x, p, u)`` at arbitrary times, shapes (k, n), (k, n), (k, m)."""
        return self._dense(np.atleast_1d(np.asarray(t, dtype=float)))

    def plot(self, ax=None, *, what: str = "x"):
        """Draws ``x*(t)`` (``what="x"``) or ``u*(t)`` (``"u"``) on a matplotlib Axes (a new one if None)."""
        if what not in ("x", "u"):
            raise InvalidArgumentError(f"what must be 'x' or 'u', got {what!r}")
        return plotting.trajectory(
            self.t,
            getattr(self, what),
            ax=ax,
            label=f"{what}* (exact)",
            ylabel="state x*(t)" if what == "x" else "control u*(t)",
            style="k-",
            lw=2,
        )


@dataclass(frozen=True)
class BVPReference:
    """Outcome of :func:`scipy.integrate.solve_bvp`. When ``success`` is False,
    ``x``, ``p``, ``u`` and ``cost`` are None and ``status``/``message`` say why."""

    success: bool
    status: int
    message: str
    nodes: int
    t: np.ndarray | None
    x: np.ndarray | None
    p: np.ndarray | None
    u: np.ndarray | None
    cost: float | None
    _sol: Any = field(repr=False, default=None)

    def at(self, t: Any) -> tuple[np.ndarray, np.ndarray]:
        """``(x, p)`` at arbitrary times from solve_bvp's interpolant."""
        if self._sol is None:
            raise ConvergenceError(f"solve_bvp did not converge (status {self.status}): {self.message}")
        y = self._sol(np.atleast_1d(np.asarray(t, dtype=float)))
        n = y.shape[0] // 2
        return y[:n].T, y[n:].T


def _frozen(problem: Problem):
    T = problem.horizon

    def at(t: float):
        tau = t / T
        A, B, Q, R = problem.A(tau), problem.B(tau), problem.Q(tau), problem.R(tau)
        RiBt = np.linalg.solve(R, B.T)
        return A, B, Q, RiBt

    return at


#: The exact solver's methods.
METHODS = ("auto", "expm", "rk4", "solve_ivp")

#: Most steps of the core's RK4 grid for which ``method="solve_ivp"`` is run: its integration is
#: Python-level, about 0.17 ms per grid step for n = 1 (T = 1e4: 35 061 steps, 5.9 s), so this is about
#: 10 s; beyond it the core's ``method="rk4"`` solves the same dichotomy.
SOLVE_IVP_MAX_STEPS = 60_000


#: The most samples a solution or a closed loop records (per segment of equal steps, for a closed loop):
#: 1e6 points of a 10-state solution are 0.2 GB of x, p and u.
MAX_POINTS = 1_000_000


def solve_exact(
    problem: Problem,
    *,
    points: int = 2001,
    method: str = "auto",
    step: float | None = None,
    rtol: float = 1e-11,
    atol: float = 1e-13,
    gains: tuple | None = None,
) -> ExactSolution:
    """Solves the fixed-endpoint LQ problem exactly by the Riccati dichotomy.

    Parameters
    ----------
    problem : Problem
    points : int
        Size of the uniform output grid on [0, T].
    method : {"auto", "expm", "rk4", "solve_ivp"}
        ``"auto"`` (default): ``"expm"`` when A, B, Q and R are constant and no ``step``
        is given, ``"rk4"`` otherwise.
        ``"expm"``: constant coefficients in closed form, ``x = e^{F_a t} x_a(0) +
        e^{F_b (t - T)} x_b(T)`` with ``F = A - S P`` at the two ARE roots, which the
        Riccati solutions never leave; its cost does not depend on T, and
        :meth:`ExactSolution.at` is exact at any time.
        ``"rk4"``: RK4 in the Rust core with step ``h = min(0.02/ρ, T/1000)``
        at each end, where ρ is the largest ``|eig(M_H)|`` over 65 points of τ
        (global error ≈ (ρh)⁴/120 ≈ 1e-9), growing into each boundary layer as
        the layer decays, up to ``0.5/ρ``; on horizons long enough for both
        layers to decay below e^-36, the middle is carried by the frozen ARE
        roots on steps growing to T/128, so the cost does not grow with T
        (the method page). Cubic Hermite interpolation between steps using the
        exact derivatives.
        ``"solve_ivp"``: the same dichotomy with :func:`scipy.integrate.solve_ivp`
        (DOP853, ``rtol``/``atol``), an independent implementation; refused beyond
        :data:`SOLVE_IVP_MAX_STEPS` steps of the ``"rk4"`` grid (about 10 s).
    step : float, optional
        A uniform RK4 step instead of the default grid (``"rk4"`` and ``"auto"``).
    gains : (K_a, K_b), optional
        Gains that size the boundary layers (``"rk4"`` and ``"solve_ivp"``) in place of the
        solver's own ARE gains at the two ends, e.g. :func:`sprl.initial_regulator`'s and
        :func:`sprl.terminal_regulator`'s.

    Returns
    -------
    ExactSolution

    Examples
    --------
    >>> import sprl
    >>> ex = sprl.solve_exact(sprl.paper_example(epsilon=0.1))
    >>> ex.x.shape, round(ex.cost, 6), bool(ex.terminal_error < 1e-9)
    ((2001, 1), 1.165539, True)
    """
    points = as_number(points, "points", low=2, high=MAX_POINTS, integer=True)
    rtol = as_number(rtol, "rtol", low=0.0, high=1.0, low_open=True)
    atol = as_number(atol, "atol", low=0.0, low_open=True)
    if gains is not None and not (isinstance(gains, (tuple, list)) and len(gains) == 2):
        raise InvalidArgumentError(
            "gains must be the pair (K_a, K_b) of gain matrices (e.g. (initial_regulator(p).K, "
            f"terminal_regulator(p).K)), got {type(gains).__name__}"
        )
    if method not in METHODS:
        raise InvalidArgumentError(f"method must be one of {', '.join(map(repr, METHODS))}, got {method!r}")
    if method == "auto":
        method = "expm" if problem.is_constant and step is None else "rk4"
    if method == "expm":
        if step is not None:
            raise InvalidArgumentError("method='expm' takes no step (it is exact at any time); use method='rk4'")
        return _solve_expm(problem, points=points)
    if method == "rk4":
        return _solve_rk4(problem, points=points, step=step, gains=gains)
    return _solve_ivp(problem, points=points, rtol=rtol, atol=atol, gains=gains)


def _endpoint_roots(problem: Problem, gains: tuple | None = None) -> tuple[np.ndarray, np.ndarray, tuple]:
    """``P_a(T)`` (stabilizing root at τ = 1), ``P_b(0)`` (anti-stabilizing root at τ = 0)
    and the layer gains ``(K_a, K_b)``, by the core's checked ARE solver (microseconds at small
    n, where scipy's four checked solves were most of a call); ``gains``, when given, size the
    layers in place of the core's own."""
    Pa_T, Pb_0, Ka, Kb = problem.core.endpoint_roots()
    if gains is not None:
        Ka, Kb = gains
    return Pa_T, Pb_0, (Ka, Kb)


class _HermiteDense:
    """``(x, p, u)`` between the RK4 grid points: cubic Hermite in x and p with
    the exact derivatives ``x' = Ax + Bu``, ``p' = -Qx - A'p``. A module-level
    class, so that a solution pickles."""

    def __init__(self, problem: Problem, tg: np.ndarray, xg: np.ndarray, pg: np.ndarray):
        self.problem, self.tg, self.xg, self.pg = problem, tg, xg, pg

    def __call__(self, ts: np.ndarray):
        prob, tg, xg, pg = self.problem, self.tg, self.xg, self.pg
        T = prob.horizon
        A, B, Q, R = prob.A, prob.B, prob.Q, prob.R
        steps = tg.size - 1
        ts = np.clip(ts, 0.0, T)
        i = np.clip(np.searchsorted(tg, ts, side="right") - 1, 0, steps - 1)
        h = (tg[i + 1] - tg[i])[:, None]
        s = (ts - tg[i]) / h[:, 0]
        ends = np.concatenate([i, i + 1])
        tau = tg[ends] / T
        At, Bt, Qt, Rt = A(tau), B(tau), Q(tau), R(tau)
        RiBt = np.linalg.solve(Rt, np.transpose(Bt, (0, 2, 1)))
        xe, pe = xg[ends], pg[ends]
        ue = -np.einsum("kij,kj->ki", RiBt, pe)
        dx = np.einsum("kij,kj->ki", At, xe) + np.einsum("kij,kj->ki", Bt, ue)
        dp = -np.einsum("kij,kj->ki", Qt, xe) - np.einsum("kji,kj->ki", At, pe)
        k = ts.size
        h00 = (2 * s**3 - 3 * s**2 + 1)[:, None]
        h10 = (s**3 - 2 * s**2 + s)[:, None]
        h01 = (-2 * s**3 + 3 * s**2)[:, None]
        h11 = (s**3 - s**2)[:, None]
        x = h00 * xe[:k] + h10 * h * dx[:k] + h01 * xe[k:] + h11 * h * dx[k:]
        p = h00 * pe[:k] + h10 * h * dp[:k] + h01 * pe[k:] + h11 * h * dp[k:]
        Ri = np.linalg.solve(R(ts / T), np.transpose(B(ts / T), (0, 2, 1)))
        u = -np.einsum("kij,kj->ki", Ri, p)
        return x, p, u


def _solve_rk4(problem: Problem, *, points: int, step: float | None, gains: tuple | None = None) -> ExactSolution:
    Pa_T, Pb_0, (Ka, Kb) = _endpoint_roots(problem, gains)
    if step is None:
        d = problem.core.solve_layered(Pa_T, Pb_0, Ka, Kb, 1)
    else:
        d = problem.core.solve_dichotomy(Pa_T, Pb_0, problem.core.exact_grid(Ka, Kb, step=step), 1)
    dense = _HermiteDense(problem, d.t, d.x, d.p)
    t = np.linspace(0.0, problem.horizon, points)
    x, p, u = dense(t)
    x[0], x[-1], p[0], p[-1] = d.x[0], d.x[-1], d.p[0], d.p[-1]
    return _result(problem, t, x, p, u, d, dense)


class _ClosedForm:
    """``(x, p, u)`` of a constant-coefficient optimum at any times, by the core's matrix
    exponentials. A module-level class, so that a solution pickles."""

    def __init__(self, problem: Problem, Pa: np.ndarray, Pb: np.ndarray):
        self.problem, self.Pa, self.Pb = problem, Pa, Pb

    def __call__(self, ts: np.ndarray):
        d = self.problem.core.solve_constant(self.Pa, self.Pb, np.clip(ts, 0.0, self.problem.horizon))
        return d.x, d.p, d.u


def _solve_expm(problem: Problem, *, points: int) -> ExactSolution:
    if not problem.is_constant:
        raise InvalidArgumentError(
            "method='expm' needs constant A, B, Q and R; use method='rk4' (or 'auto') for time-varying coefficients"
        )
    Pa, Pb, _ = _endpoint_roots(problem)
    dense = _ClosedForm(problem, Pa, Pb)
    t = np.linspace(0.0, problem.horizon, points)
    d = problem.core.solve_constant(Pa, Pb, t)
    return _result(problem, t, d.x, d.p, d.u, d, dense)


def _result(problem: Problem, t, x, p, u, d, dense) -> ExactSolution:
    cost, miss = float(d.cost), float(np.linalg.norm(x[-1] - problem.xT))
    _check_result(problem, cost, miss, x, u)
    return ExactSolution(t, x, p, u, cost, miss, np.vstack([d.a, d.b]), dense)


#: The exact solution's terminal miss, relative to the endpoints' scale, above which it is refused.
MAX_RELATIVE_MISS = 1e-6


def _check_result(problem: Problem, cost: float, miss: float, x: np.ndarray, u: np.ndarray) -> None:
    """A result is reported only when it is finite, its cost is not negative (Q ⪰ 0, R ≻ 0) and it
    meets the terminal condition to MAX_RELATIVE_MISS."""
    scale = max(1.0, float(np.abs(problem.x0).max()), float(np.abs(problem.xT).max()))
    if not (np.isfinite(cost) and np.all(np.isfinite(x)) and np.all(np.isfinite(u))):
        raise NonFiniteError("the exact solution is not finite (the problem overflows double precision); rescale it")
    if cost < -1e-9 * max(1.0, abs(cost)) or miss > MAX_RELATIVE_MISS * scale:
        raise ConvergenceError(
            f"the exact solution is inaccurate (cost {cost:.6g}, terminal miss {miss:.2e}): the step is too coarse "
            "for the problem or the problem is ill-conditioned at this horizon; use the default step or "
            "method='solve_ivp'"
        )


class _LayerDense:
    """``(x, p, u)`` from the dense outputs of the four solve_ivp runs (picklable)."""

    def __init__(self, problem: Problem, pa, pb, xa, xb):
        self.problem, self.pa, self.pb, self.xa, self.xb = problem, pa, pb, xa, xb

    def __call__(self, ts: np.ndarray):
        prob = self.problem
        n, T = prob.states, prob.horizon
        ts = np.clip(ts, 0.0, T)
        Xa, Xb = self.xa(ts).T, self.xb(ts).T
        Pas = self.pa(ts)[: n * n].T.reshape(-1, n, n)
        Pbs = self.pb(ts)[: n * n].T.reshape(-1, n, n)
        p = np.einsum("kij,kj->ki", Pas, Xa) + np.einsum("kij,kj->ki", Pbs, Xb)
        RiBt = np.linalg.solve(prob.R(ts / T), np.transpose(prob.B(ts / T), (0, 2, 1)))
        return Xa + Xb, p, -np.einsum("kij,kj->ki", RiBt, p)


def _solve_ivp(
    problem: Problem, *, points: int, rtol: float, atol: float, method: str = "DOP853", gains: tuple | None = None
) -> ExactSolution:
    from scipy.integrate import solve_ivp  # on first use: scipy.integrate is most of `import sprl`'s time

    n = problem.states
    T = problem.horizon
    at = _frozen(problem)
    Pa_T, Pb_0, (Ka, Kb) = _endpoint_roots(problem, gains)
    # Its cost before the work: the core's grid resolves the same layers.
    try:
        steps = problem.core.exact_grid(Ka, Kb).size - 1
    except InvalidArgumentError:
        steps = float("inf")  # beyond the core's own step budget
    if steps > SOLVE_IVP_MAX_STEPS:
        raise InvalidArgumentError(
            f"method='solve_ivp' would integrate the layers in Python over about {steps:.3g} steps (the core's grid), "
            f"beyond its budget of {SOLVE_IVP_MAX_STEPS:.0e} (about 10 s); use method='rk4' (the core's solver of "
            "the same dichotomy) or a shorter horizon"
        )
    nn = n * n

    def riccati(t, y):
        A, B, Q, RiBt = at(t)
        P = y[:nn].reshape(n, n)
        Phi = y[nn:].reshape(n, n)
        S = B @ RiBt
        dP = -(A.T @ P + P @ A - P @ S @ P + Q)
        M = A - S @ P
        return np.concatenate([dP.ravel(), (-Phi @ M).ravel()])

    y_T = np.concatenate([Pa_T.ravel(), np.eye(n).ravel()])
    back = solve_ivp(riccati, (T, 0.0), y_T, method=method, rtol=rtol, atol=atol, dense_output=True)
    y_0 = np.concatenate([Pb_0.ravel(), np.eye(n).ravel()])
    fwd = solve_ivp(riccati, (0.0, T), y_0, method=method, rtol=rtol, atol=atol, dense_output=True)
    for sol, name in ((back, "P_a"), (fwd, "P_b")):
        if not sol.success:
            raise ConvergenceError(f"integrating {name} failed: {sol.message}")
    Phi = back.y[nn:, -1].reshape(n, n)  # Φ(T, 0): x_a(T) = Φ x_a(0)
    Psi = fwd.y[nn:, -1].reshape(n, n)  # Ψ(0, T): x_b(0) = Ψ x_b(T)
    a, b = _core.solve_split(Phi, Psi, problem.x0, problem.xT)

    Pa = lambda t: back.sol(t)[:nn].reshape(n, n)  # noqa: E731
    Pb = lambda t: fwd.sol(t)[:nn].reshape(n, n)  # noqa: E731

    def layer(P):
        def f(t, x):
            A, B, Q, RiBt = at(t)
            return (A - B @ RiBt @ P(t)) @ x

        return f

    xa = solve_ivp(layer(Pa), (0.0, T), a, method=method, rtol=rtol, atol=atol * 1e-3, dense_output=True)
    xb = solve_ivp(layer(Pb), (T, 0.0), b, method=method, rtol=rtol, atol=atol * 1e-3, dense_output=True)
    for sol, name in ((xa, "x_a"), (xb, "x_b")):
        if not sol.success:
            raise ConvergenceError(f"integrating {name} failed: {sol.message}")

    dense = _LayerDense(problem, back.sol, fwd.sol, xa.sol, xb.sol)
    t = np.linspace(0.0, T, int(points))
    x, p, u = dense(t)
    # Endpoints straight from the layer values (no interpolation).
    x[0] = a + xb.y[:, -1]
    x[-1] = xa.y[:, -1] + b
    cost = 0.5 * (p[0] @ x[0] - p[-1] @ x[-1])
    return ExactSolution(t, x, p, u, float(cost), float(np.linalg.norm(x[-1] - problem.xT)), np.vstack([a, b]), dense)


def solve_bvp_reference(
    problem: Problem, *, tol: float = 1e-10, nodes: int | None = None, max_nodes: int = 200_000, points: int = 2001
) -> BVPReference:
    """Solves the Hamiltonian two-point BVP with :func:`scipy.integrate.solve_bvp`.

    Parameters
    ----------
    problem : Problem
    tol : float
        solve_bvp's relative residual tolerance.
    nodes : int, optional
        Initial mesh size (default ``max(101, 20 T + 1)`` so the layers are resolved, at most
        ``max_nodes``).
    max_nodes : int
        solve_bvp's node limit, at most ``MAX_POINTS`` (1e6); exceeding it is reported as ``status = 1``.
    points : int
        Size of the uniform output grid, 2 to ``MAX_POINTS``.

    Returns
    -------
    BVPReference
        With ``success``, ``status`` and ``message`` always set.

    Examples
    --------
    The independent reference agrees with the Riccati dichotomy:

    >>> import numpy as np, sprl
    >>> p = sprl.paper_example(epsilon=0.1)
    >>> ref = sprl.solve_bvp_reference(p)
    >>> ref.success, bool(np.max(np.abs(ref.x - sprl.solve_exact(p).x)) < 1e-8)
    (True, True)
    """
    from scipy.integrate import solve_bvp  # on first use, as in _solve_ivp

    n = problem.states
    T = problem.horizon
    A, B, Q, R = problem.A, problem.B, problem.Q, problem.R

    def fun(t, y):
        tau = t / T
        At, Bt, Qt, Rt = A(tau), B(tau), Q(tau), R(tau)
        St = np.einsum("kij,kjl->kil", Bt, np.linalg.solve(Rt, np.transpose(Bt, (0, 2, 1))))
        x, p = y[:n].T, y[n:].T
        dx = np.einsum("kij,kj->ki", At, x) - np.einsum("kij,kj->ki", St, p)
        dp = -np.einsum("kij,kj->ki", Qt, x) - np.einsum("kji,kj->ki", At, p)
        return np.vstack([dx.T, dp.T])

    def bc(ya, yb):
        return np.concatenate([ya[:n] - problem.x0, yb[:n] - problem.xT])

    max_nodes = as_number(max_nodes, "max_nodes", low=2, high=MAX_POINTS, integer=True)
    points = as_number(points, "points", low=2, high=MAX_POINTS, integer=True)
    if nodes is None:
        k = int(min(max(101, 20 * T + 1), max_nodes))
    else:
        k = as_number(nodes, "nodes", low=2, high=max_nodes, integer=True)
    mesh = np.linspace(0.0, T, k)
    s = mesh / T
    guess = np.vstack([(np.outer(problem.x0, 1 - s) + np.outer(problem.xT, s)), np.zeros((n, k))])
    with np.errstate(all="ignore"):
        res = solve_bvp(fun, bc, mesh, guess, tol=tol, max_nodes=max_nodes)
    if not res.success:
        return BVPReference(False, int(res.status), str(res.message), int(res.x.size), None, None, None, None, None)
    t = np.linspace(0.0, T, points)
    y = res.sol(t)
    x, p = y[:n].T, y[n:].T
    RiBt = np.linalg.solve(R(t / T), np.transpose(B(t / T), (0, 2, 1)))
    u = -np.einsum("kij,kj->ki", RiBt, p)
    cost = 0.5 * (p[0] @ x[0] - p[-1] @ x[-1])
    return BVPReference(True, int(res.status), str(res.message), int(res.x.size), t, x, p, u, float(cost), res.sol)
