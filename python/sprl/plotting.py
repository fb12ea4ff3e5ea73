"""Figures, drawn on :class:`matplotlib.figure.Figure` objects: no pyplot
state and no backend switch, so a user's matplotlib setup is left alone.
matplotlib is imported on first use."""

from __future__ import annotations

import itertools
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from .errors import InvalidArgumentError

__all__ = ["new_figure", "figure1", "error_vs_epsilon", "exact_optimum", "trajectory", "compare"]


def new_figure(rows: int = 1, cols: int = 1, *, size: tuple[float, float] = (6.0, 4.5)):
    """A :class:`~matplotlib.figure.Figure` with a grid of axes, ``(fig, axes[rows][cols])``."""
    from matplotlib.figure import Figure

    fig = Figure(figsize=size)
    axes = fig.subplots(rows, cols, squeeze=False)
    return fig, axes


def figure1(cases: Sequence[Mapping[str, Any]]):
    """The paper's Figure 1: x(t) (top) and u(t) (bottom) against τ for each ε.

    Parameters
    ----------
    cases
        One mapping per column with ``epsilon``, ``horizon``, ``exact``
        (:class:`sprl.ExactSolution`) and ``runs``, a mapping of label to
        :class:`sprl.ClosedLoop`.
    """
    fig, axes = new_figure(2, len(cases), size=(4.2 * len(cases), 6.4))
    styles = ("C0--", "C3:", "C2-.")
    for j, case in enumerate(cases):
        T, exact = case["horizon"], case["exact"]
        for row, (key, label) in enumerate((("x", "x(t)"), ("u", "u(t)"))):
            ax = axes[row][j]
            ax.plot(exact.t / T, getattr(exact, key)[:, 0], "k-", lw=2, label="optimal (exact)")
            for style, (name, run) in zip(styles, case["runs"].items()):
                ax.plot(run.t / T, getattr(run, key)[:, 0], style, lw=1.6, label=name)
            ax.set_title(f"({'abc'[j] if row == 0 else 'def'[j]}) {label}, ε = {case['epsilon']:g}")
            ax.set_xlabel("τ = t/T")
            ax.set_ylabel(label)
            ax.grid(alpha=0.3)
            if row == 0 and j == 0:
                ax.legend(fontsize=8)
    fig.tight_layout()
    return fig


def error_vs_epsilon(
    eps: np.ndarray,
    errors: Mapping[str, np.ndarray],
    slopes: Mapping[str, Any],
    *,
    bands: Mapping[str, np.ndarray] | None = None,
):
    """Max state error against ε on log-log axes, one line per composite, with fitted slopes.

    ``slopes`` maps each name to a slope or to ``(slope, half-width of its 95 % interval)``;
    ``bands`` (optional) to the standard deviation drawn as a band around the line.
    """
    fig, axes = new_figure(size=(5.8, 4.4))
    ax = axes[0][0]
    # As many markers as curves (zip with a short list dropped the fifth: issue 22's learned order 2).
    markers = itertools.cycle(("o-", "s--", "^:", "d-.", "v-", "P--", "X:"))
    for marker, (name, err) in zip(markers, errors.items()):
        s = slopes[name]
        s, ci = (s, None) if np.isscalar(s) else s
        label = f"{name} (slope {s:.2f}" + (f" ± {ci:.2f})" if ci is not None and np.isfinite(ci) else ")")
        (line,) = ax.loglog(eps, err, marker, label=label)
        if bands is not None and name in bands:
            lo = np.maximum(err - bands[name], err * 1e-3)
            ax.fill_between(eps, lo, err + bands[name], color=line.get_color(), alpha=0.2)
    ax.set_xlabel("ε = 1/T")
    ax.set_ylabel("max |x(t) - x*(t)|")
    ax.grid(alpha=0.3, which="both")
    ax.legend(fontsize=8)
    fig.tight_layout()
    return fig


def exact_optimum(t: np.ndarray, x: np.ndarray, u: np.ndarray, horizon: float):
    """x*(t) and u*(t) of the exact optimum."""
    fig, axes = new_figure(2, 1, size=(6.0, 5.0))
    a1, a2 = axes[0][0], axes[1][0]
    a1.plot(t, x)
    a1.set_ylabel("x*(t)")
    a2.plot(t, u)
    a2.set_ylabel("u*(t)")
    a2.set_xlabel("t")
    a1.set_title(f"exact optimum, T = {horizon:g}")
    fig.tight_layout()
    return fig


def _axes(ax):
    if ax is not None:
        return ax
    _, axes = new_figure()
    return axes[0][0]


def trajectory(
    t: np.ndarray,
    values: np.ndarray,
    *,
    ax=None,
    label: str = "",
    ylabel: str = "",
    style: str = "-",
    components: Sequence[int] | None = None,
    **kw,
):
    """Draws the columns of ``values`` (k, d) against t on ``ax`` (a new figure's if None) and returns ax.

    All components share the style; the legend names the series once.
    """
    ax = _axes(ax)
    values = np.asarray(values)
    cols = range(values.shape[1]) if components is None else components
    for j, i in enumerate(cols):
        ax.plot(t, values[:, i], style, label=(label or None) if j == 0 else None, **kw)
    ax.set_xlabel("t")
    if ylabel:
        ax.set_ylabel(ylabel)
    ax.grid(alpha=0.3)
    return ax


def compare(
    exact,
    *runs,
    labels: Sequence[str] | None = None,
    size: tuple[float, float] | None = None,
    errors: bool = False,
):
    """x(t) (top) and u(t) (bottom) of the exact optimum and each closed-loop run, with a legend.

    Parameters
    ----------
    exact : ExactSolution or None
    runs : ClosedLoop
        Labelled by ``labels`` or by their form.
    errors : bool
        Add a third panel, ``max_i |x_i(t) − x*_i(t)|`` of each run on a log scale (needs ``exact``): runs
        that lie on top of each other and of the optimum are told apart there.

    Returns
    -------
    matplotlib.figure.Figure

    Examples
    --------
    >>> import sprl
    >>> from sprl.plotting import compare
    >>> p = sprl.paper_example(epsilon=0.1)
    >>> run = sprl.simulate_composite(p, sprl.learn_regulators(p).composite_gains(), form="feedback")
    >>> fig = compare(sprl.solve_exact(p), run, labels=["learned, feedback form"])
    >>> [ax.get_ylabel() for ax in fig.axes]
    ['state x(t)', 'control u(t)']

    ``fig.savefig("compare.png")`` writes it; no pyplot state is touched.
    """
    if errors and exact is None:
        raise InvalidArgumentError("compare(errors=True) needs the exact solution")
    rows = 3 if errors else 2
    fig, axes = new_figure(rows, 1, size=size or (7.0, 3.0 * rows))
    ax_x, ax_u = axes[0][0], axes[1][0]
    if exact is not None:
        trajectory(exact.t, exact.x, ax=ax_x, label="optimal (exact)", style="k-", lw=2)
        trajectory(exact.t, exact.u, ax=ax_u, label="optimal (exact)", style="k-", lw=2)
    names = list(labels) if labels is not None else [getattr(r, "form", f"run {i}") for i, r in enumerate(runs)]
    styles = ("C0--", "C3:", "C2-.", "C1--", "C4:", "C5-.")
    for i, (run, name) in enumerate(zip(runs, names)):
        trajectory(run.t, run.x, ax=ax_x, label=name, style=styles[i % len(styles)], lw=1.4)
        trajectory(run.t, run.u, ax=ax_u, label=name, style=styles[i % len(styles)], lw=1.4)
    n = exact.x.shape[1] if exact is not None else (runs[0].x.shape[1] if runs else 1)
    m = exact.u.shape[1] if exact is not None else (runs[0].u.shape[1] if runs else 1)
    ax_x.set_ylabel("state x(t)" + (f", all {n} components" if n > 1 else ""))
    ax_u.set_ylabel("control u(t)" + (f", all {m} components" if m > 1 else ""))
    ax_x.legend(fontsize=8, loc="best")
    if errors:
        ax_e = axes[2][0]
        for i, (run, name) in enumerate(zip(runs, names)):
            gap = np.abs(np.asarray(run.x) - exact.at(run.t)[0]).max(axis=1)
            ax_e.semilogy(run.t, np.maximum(gap, 1e-16), styles[i % len(styles)], label=name, lw=1.4)
        ax_e.set_xlabel("t")
        ax_e.set_ylabel("|x(t) − x*(t)|")
        ax_e.grid(alpha=0.3, which="both")
    fig.tight_layout()
    return fig
