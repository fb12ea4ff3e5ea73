import numpy as np
import pytest

from sprl import (
    CompositeGains,
    NonFiniteError,
    ShapeError,
    compare,
    initial_regulator,
    paper_example,
    simulate_composite,
    solve_exact,
    terminal_regulator,
)


def model_gains(p):
    return CompositeGains.from_regulators(initial_regulator(p), terminal_regulator(p))


def test_o_epsilon_slope():
    Ts = np.array([10.0, 20.0, 40.0, 80.0])
    errs = []
    for T in Ts:
        p = paper_example(horizon=T)
        errs.append(compare(simulate_composite(p, model_gains(p)), solve_exact(p)).max_state_error)
    slope = np.polyfit(np.log(Ts), np.log(errs), 1)[0]
    # Theorem 2.1: O(ε) = O(1/T); a fitted slope of about -1.
    assert -1.15 < slope < -0.85, (slope, errs)


@pytest.mark.parametrize("form", ["additive", "feedback", "switching", "replanned"])
def test_every_form_tracks_the_optimum_at_T10(form):
    p = paper_example(horizon=10.0)
    m = compare(simulate_composite(p, model_gains(p), form=form), solve_exact(p))
    # O(ε) with ε = 0.1 and small constants: errors well below 1e-2.
    assert m.max_state_error < 1e-2 and m.max_control_error < 2e-2


def test_replanning_cuts_terminal_miss_100x():
    p = paper_example(horizon=10.0)
    g = model_gains(p)
    add = simulate_composite(p, g, form="additive")
    rep = simulate_composite(p, g, form="replanned")
    assert rep.terminal_error * 100 <= add.terminal_error, (rep.terminal_error, add.terminal_error)


def test_switching_needs_scalar():
    from sprl import Problem

    p = Problem.create([[0.0, 1.0], [-1.0, -1.0]], [[0.0], [1.0]], np.eye(2), [[1.0]], horizon=10,
                       x0=[1, 0], xT=[0, 1])
    with pytest.raises(ShapeError, match="scalar"):
        simulate_composite(p, model_gains(p), form="switching")
    # The general forms work for n > 1.
    m = compare(simulate_composite(p, model_gains(p), form="feedback"), solve_exact(p))
    assert m.max_state_error < 0.05


def test_unidentified_estimates_are_a_typed_error_not_a_nan_run():
    nan = np.full((1, 1), np.nan)
    with pytest.raises(NonFiniteError, match="longer window"):
        CompositeGains.from_estimates([[0.4]], [[-2.7]], nan, nan, [[-1.0]], [[1.0]])


def test_every_form_is_the_optimum_on_an_lti_plant(third_order):
    # With the ARE gains of a time-invariant plant the composite is the optimum itself
    # (P_a, P_b constant), so each form must match the independent dichotomy solve
    # to integration accuracy: both run RK4 at h = 0.01 on rates ~1 (~1e-10).
    from sprl import Additive, Feedback, Problem, Replanned

    A, B = third_order
    p = Problem.create(A, B, np.eye(3), [[1.0]], horizon=20.0, x0=[1, 0, 0], xT=[0, 0, 1])
    exact = solve_exact(p)
    for form in (Additive(), Feedback(), Replanned(), Replanned(replan_every=9)):
        m = compare(simulate_composite(p, model_gains(p), form=form), exact)
        assert m.max_state_error < 1e-8 and m.terminal_error < 1e-8, (form, m)
        assert m.cost == pytest.approx(exact.cost, rel=1e-8)
