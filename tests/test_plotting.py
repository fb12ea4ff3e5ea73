"""Figures on matplotlib Axes: labels, legends, every run drawn."""

import numpy as np
import pytest

import sprl
from sprl import plotting

pytest.importorskip("matplotlib")


@pytest.fixture(scope="module")
def runs():
    p = sprl.paper_example(epsilon=0.1)
    exact = sprl.solve_exact(p, points=201)
    model = sprl.CompositeGains.from_regulators(sprl.initial_regulator(p), sprl.terminal_regulator(p))
    return exact, [sprl.simulate_composite(p, model, form=f) for f in ("feedback", "replanned")]


def test_solution_and_run_plot_on_given_axes(runs):
    exact, (fb, _) = runs
    fig, axes = plotting.new_figure()
    ax = axes[0][0]
    assert exact.plot(ax) is ax and fb.plot(ax, what="x") is ax
    assert len(ax.lines) == 2 and ax.get_xlabel() == "t" and ax.get_ylabel() == "state x(t)"
    np.testing.assert_array_equal(ax.lines[0].get_xdata(), exact.t)
    assert fb.plot(what="u").get_ylabel() == "control u(t)"  # a new figure when no axes are given
    with pytest.raises(sprl.InvalidArgumentError):
        exact.plot(what="p")


def test_compare_draws_every_run_with_a_legend(runs):
    exact, fb_rp = runs
    fig = plotting.compare(exact, *fb_rp, labels=["feedback", "re-planned"])
    ax_x, ax_u = fig.axes
    assert [t.get_text() for t in ax_x.get_legend().get_texts()] == ["optimal (exact)", "feedback", "re-planned"]
    assert len(ax_x.lines) == 3 and len(ax_u.lines) == 3
    assert ax_x.get_ylabel().startswith("state") and ax_u.get_ylabel().startswith("control")


def test_figure1_has_labelled_axes(runs):
    exact, (fb, rp) = runs
    fig = plotting.figure1([{"epsilon": 0.1, "horizon": 10.0, "exact": exact, "runs": {"feedback": fb}}])
    assert [ax.get_ylabel() for ax in fig.axes] == ["x(t)", "u(t)"]


def test_compare_tells_overlapping_runs_apart_by_their_error(runs):
    """The third panel is each run's max |x − x*| along t, from the exact solution: the numbers drawn are
    the runs' own distances (checked against sprl.compare's maximum)."""
    exact, fb_rp = runs
    fig = plotting.compare(exact, *fb_rp, errors=True)
    ax_e = fig.axes[2]
    assert ax_e.get_yscale() == "log" and len(ax_e.lines) == 2
    for line, run in zip(ax_e.lines, fb_rp):
        assert np.max(line.get_ydata()) == pytest.approx(sprl.compare(run, exact).max_state_error, rel=1e-9)
    with pytest.raises(sprl.InvalidArgumentError, match="exact solution"):
        plotting.compare(None, *fb_rp, errors=True)


def test_error_vs_epsilon_draws_every_curve():
    eps = np.array([0.2, 0.1])
    curves = {f"c{i}": eps**i for i in range(1, 7)}
    fig = plotting.error_vs_epsilon(eps, curves, {k: float(i) for i, k in enumerate(curves, 1)})
    assert len(fig.axes[0].lines) == 6  # a fixed list of markers used to drop the fifth and later
