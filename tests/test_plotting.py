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
