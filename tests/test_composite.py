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

    p = Problem.create([[0.0, 1.0], [-1.0, -1.0]], [[0.0], [1.0]], np.eye(2), [[1.0]], horizon=10, x0=[1, 0], xT=[0, 1])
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


# Issue 25: the closed loop is stable for every plant the exact solver accepts.

CHAIN_A = np.array([[-0.6, 0.3, 0.0], [0.3, -0.6, 0.3], [0.0, 0.3, -0.5]])
CHAIN_B = np.array([[1.0], [0.0], [0.0]])

# Jiang & Jiang (2012)'s turbocharged diesel engine (6 states, 2 inputs; modes -85 ... -0.023 1/s).
ENGINE_A = np.array(
    [
        [-0.4125, -0.0248, 0.0741, 0.0089, 0, 0],
        [101.5873, -7.2651, 2.7608, 2.8068, 0, 0],
        [0.0704, 0.0085, -0.0741, -0.0089, 0, 0.0200],
        [0.0878, 0.2672, 0, -0.3674, 0.0044, 0.3962],
        [-1.8414, 0.0990, 0, 0, -0.0343, -0.0330],
        [0, 0, 0, -359.0, 187.5364, -87.0316],
    ]
)
ENGINE_B = np.array([[-0.0042, 0.0064], [-1.0360, 1.5849], [0.0042, 0], [0.1261, 0], [0, -0.0168], [0, 0]])


def run_controller_in_dop853(p, ctrl, t, rtol=1e-12, method="DOP853", **kw):
    from scipy.integrate import solve_ivp

    def f(s, x):
        A, B, _, _ = p.at(s / p.horizon)
        return A @ x + B @ ctrl(s, x)

    sol = solve_ivp(f, (0.0, p.horizon), p.x0, method=method, rtol=rtol, atol=1e-2 * rtol, dense_output=True, **kw)
    assert sol.success
    return sol.sol(t).T


@pytest.mark.parametrize("T", [10.0, 100.0, 1000.0, 1e4])
def test_the_terminal_layer_does_not_blow_up_on_a_three_state_chain(T):
    # Issue 25: the terminal layer (eigenvalues up to 2.34) walked forward from t = 0 amplified rounding by
    # e^94: a miss of 5.3e4 at T = 20 and 7e21 at T = 40. Propagated backward from T it is exact, and the
    # simulation matches the same Controller in an independent DOP853 run (rtol 1e-12) to 1e-8 (the RK4
    # step's error at h rho = 0.023 is ~1e-9).
    from sprl import Problem

    p = Problem.create(CHAIN_A, CHAIN_B, np.eye(3), [[0.2]], horizon=T, x0=np.zeros(3), xT=[1.0, 0.8, 0.6])
    g = model_gains(p)
    run = simulate_composite(p, g, form="feedback")
    ref = run_controller_in_dop853(p, g.controller(horizon=T, x0=p.x0, xT=p.xT), run.t)
    assert np.abs(run.x - ref).max() < 1e-8
    exact = solve_exact(p)
    # On a time-invariant plant the composite is the optimum.
    assert run.terminal_error < 1e-8 and run.cost == pytest.approx(exact.cost, rel=1e-8)


def test_the_stiff_engine_runs_in_every_form():
    # Issue 25: the 6-state engine (a -85 1/s mode, T = 50) raised NonFiniteError in the additive and feedback
    # forms. On this LTI plant every form is the optimum: the step control resolves the fast layer
    # (h|lambda| <= 0.01 while it lives), so cost and states match the exact solve to RK4 accuracy
    # (measured: cost 1e-11 relative, states 1.5e-9).
    from sprl import Problem

    p = Problem.create(ENGINE_A, ENGINE_B, np.eye(6), np.eye(2), horizon=50.0, x0=np.ones(6), xT=np.zeros(6))
    exact = solve_exact(p)
    for form in ("additive", "feedback", "replanned"):
        m = compare(simulate_composite(p, model_gains(p), form=form), exact)
        assert m.cost == pytest.approx(m.optimal_cost, rel=1e-8)
        assert m.terminal_error < 1e-8 and m.max_state_error < 1e-7, (form, m)


@pytest.mark.parametrize("a", [-1e4])
def test_a_fast_scalar_layer_is_resolved(a):
    # Issue 25: A = -1e4 gave J = 270 000 against J* = 8 100 and a miss of 0.85 (a 1e-4 s layer on a 0.01 s
    # step). Target: J within 1e-3 relative of J* (measured: ~1e-10).
    from sprl import Problem

    p = Problem.create([[a]], [[1.0]], [[1.0]], [[1.0]], horizon=10.0, x0=[0.5], xT=[0.9])
    exact = solve_exact(p)
    for form in ("feedback", "replanned", "additive"):
        run = simulate_composite(p, model_gains(p), form=form)
        assert run.cost == pytest.approx(exact.cost, rel=1e-3) and run.terminal_error < 1e-6, (form, run.cost)
        # The recorded grid resolves the layer, so the metrics see it.
        assert np.sum(run.t > p.horizon - 10 / abs(a)) >= 100


def test_composites_refuse_layers_that_do_not_decay():
    from sprl import AssumptionError, CompositeGains

    with pytest.raises(AssumptionError, match="left half-plane"):
        CompositeGains([[0.0]], [[-3.0]], [[0.1]], [[1.5]])
    with pytest.raises(AssumptionError, match="right half-plane"):
        CompositeGains([[0.4]], [[-3.0]], [[-1.4]], [[-0.2]])


def random_plant(seed):
    """n <= 6 states, modes log-uniform in magnitude over 1e-2 ... 1e3, stable and unstable."""
    from sprl import Problem

    rng = np.random.default_rng(seed)
    n, m = int(rng.integers(1, 7)), int(rng.integers(1, 3))
    mags = 10 ** rng.uniform(-2, 3, n)
    A = np.diag(mags * rng.choice([-1.0, 1.0], n))
    S = rng.normal(size=(n, n)) + 2 * np.eye(n)
    A = S @ A @ np.linalg.inv(S)
    B = rng.normal(size=(n, m))
    return Problem.create(
        A, B, np.eye(n), np.eye(m), horizon=float(rng.choice([5.0, 20.0])), x0=rng.normal(size=n), xT=rng.normal(size=n)
    )


@pytest.mark.parametrize("seed", range(10))
def test_simulation_and_controller_agree_in_an_independent_solver(seed):
    # The core's simulation against the deployable Controller integrated by scipy's Radau (implicit: the
    # closed loops are stiff, and DOP853 at rtol 1e-10 was itself 2e-6 off on seed 4), rtol 1e-10: the same
    # law, integrated two ways, agrees to 1e-7 of the state's scale on random stable and unstable plants
    # whose layer rates span 1e-2 ... 1e3 (measured at rtol 1e-11: up to 3e-9 of it).
    p = random_plant(seed)
    g = model_gains(p)
    run = simulate_composite(p, g, form="feedback")
    A, B, _, _ = p.at(0.0)
    ref = run_controller_in_dop853(
        p, g.controller(horizon=p.horizon, x0=p.x0, xT=p.xT), run.t, rtol=1e-10, method="Radau", jac=A - B @ g.Ka
    )
    scale = max(1.0, np.abs(ref).max())
    assert np.abs(run.x - ref).max() <= 1e-7 * scale


def test_a_composite_beyond_its_theory_is_flagged(monkeypatch, tmp_path):
    # Issue 25: `sprl solve` printed J = 4.3e29 with exit 0. Gains of another plant (a = -5) on the paper's:
    # cost 2.6x the optimum and a miss of 0.54 at eps = 0.1, far beyond O(eps); the model's own gains are
    # within it (no warnings).
    from sprl import Problem
    from sprl.cli import RESULT_WARNING, main

    p = paper_example(epsilon=0.1)
    wrong = Problem.create([[-5.0]], [[1.0]], [[1.0]], [[1.0]], horizon=10.0, x0=[0.5], xT=[0.9])
    exact = solve_exact(p)
    m = compare(simulate_composite(p, model_gains(wrong)), exact)
    assert len(m.warnings) == 2 and "exceeds the optimum" in m.warnings[0] and "misses x(T)" in m.warnings[1]
    assert compare(simulate_composite(p, model_gains(p)), exact).warnings == ()
    # The command line reports them and exits 4.
    import sprl.summary

    real = sprl.summary.solve_problem

    def flagged(*args, **kwargs):
        out = real(*args, **kwargs)
        out["warnings"] = ["model: injected"]
        return out

    monkeypatch.setattr(sprl.summary, "solve_problem", flagged)
    path = tmp_path / "p.toml"
    path.write_text(
        "horizon = 10.0\nx0 = [0.5]\nxT = [0.9]\n[coefficients]\nA = [[-1.0]]\nB = [[1.0]]\nQ = [[1.0]]\nR = [[1.0]]\n",
        encoding="utf-8",
    )
    assert main(["solve", str(path), "--no-learning", "--quiet"]) == RESULT_WARNING
