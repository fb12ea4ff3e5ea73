import numpy as np
import pytest

from sprl import InvalidArgumentError, Problem, paper_example, solve_bvp_reference, solve_exact


def two_state(T):
    A = lambda t: [[0.0, 1.0], [-1.0 - 0.5 * t, -0.4 + 0.2 * np.sin(2 * t)]]  # noqa: E731
    return Problem.create(
        A, lambda t: [[0.0], [1.0 + 0.3 * t]], np.eye(2), [[1.0]], horizon=T, x0=[1.0, -0.5], xT=[0.3, 0.2]
    )


@pytest.mark.parametrize(
    "make, T",
    # 100, 200 and 1000 are long enough for the layered grid (graded layers, the middle on the frozen roots).
    [(lambda T: paper_example(horizon=T), T) for T in (1.0, 5.0, 20.0, 100.0, 1000.0)]
    + [(two_state, T) for T in (2.0, 10.0, 40.0, 200.0)],
)
def test_dichotomy_agrees_with_solve_bvp(make, T):
    prob = make(T)
    ex = solve_exact(prob)
    ref = solve_bvp_reference(prob, tol=1e-10)
    assert ref.success, ref.message
    xr, pr = ref.at(ex.t)
    # Both solvers run at ~1e-10 tolerances; the issue asks for 1e-8 agreement.
    assert np.abs(ex.x - xr).max() < 1e-8
    assert np.abs(ex.p - pr).max() < 1e-8
    assert ex.cost == pytest.approx(ref.cost, rel=1e-8)
    assert ex.terminal_error < 1e-10
    np.testing.assert_allclose(ex.x[0], prob.x0, atol=1e-10)


def test_long_horizon_meets_both_endpoints():
    prob = paper_example(horizon=1e4)
    ex = solve_exact(prob, points=101)
    assert ex.terminal_error < 1e-8
    assert abs(ex.x[0, 0] - 0.5) < 1e-8
    # In the middle the optimum rests at the turnpike x = 0.
    assert abs(ex.x[50, 0]) < 1e-12


def test_bvp_failure_is_reported_not_raised():
    ref = solve_bvp_reference(paper_example(horizon=50.0), nodes=5, max_nodes=10)
    assert not ref.success
    assert ref.status == 1 and ref.x is None and "nodes" in ref.message.lower()


@pytest.mark.parametrize("T", [3.0, 30.0])
def test_rust_rk4_and_scipy_dichotomies_agree(T):
    prob = two_state(T)
    a = solve_exact(prob, method="rk4")
    b = solve_exact(prob, method="solve_ivp")
    # Two independent integrations of the same dichotomy (RK4 ~1e-9, DOP853 at rtol 1e-11).
    assert np.abs(a.x - b.x).max() < 1e-8 and np.abs(a.u - b.u).max() < 1e-8
    assert a.cost == pytest.approx(b.cost, rel=1e-9)


def test_two_scale_grid_matches_a_uniform_fine_grid():
    # T = 200 is long enough for the coarse middle (layers decay below e^-36 within ~25 time units).
    prob = two_state(200.0)
    coarse = solve_exact(prob)
    fine = solve_exact(prob, step=0.005)
    assert np.abs(coarse.x - fine.x).max() < 1e-9
    assert np.abs(coarse.u - fine.u).max() < 1e-9
    assert coarse.cost == pytest.approx(fine.cost, rel=1e-10)


def constant_plant(T, seed=0, n=4, m=2):
    rng = np.random.default_rng(seed)
    A, B = rng.standard_normal((n, n)), rng.standard_normal((n, m))
    return Problem.create(A, B, np.eye(n), np.eye(m), horizon=T, x0=np.ones(n), xT=-np.linspace(1, 2, n))


@pytest.mark.parametrize("T", [0.5, 5.0, 30.0])
@pytest.mark.parametrize("seed", [0, 1])
def test_closed_form_agrees_with_solve_bvp_and_rk4(T, seed):
    prob = constant_plant(T, seed)
    assert prob.is_constant
    ex = solve_exact(prob)  # "auto": the closed form
    # solve_bvp at tol 1e-9: at 1e-10 its mesh runs away on seed 1, T = 0.5 (costate 1.7e4) on some
    # machines (191 297 nodes in 82 s, scipy 1.17 on an AMD EPYC); at 1e-9 it meets the closed form to
    # 1e-11 in x and 2e-9 in p on all six cases. The closed form is exact to rounding.
    ref = solve_bvp_reference(prob, tol=1e-9)
    assert ref.success, ref.message
    xr, pr = ref.at(ex.t)
    assert np.abs(ex.x - xr).max() < 1e-8 and np.abs(ex.p - pr).max() < 1e-8
    assert ex.cost == pytest.approx(ref.cost, rel=1e-8)
    assert ex.terminal_error < 1e-12 and np.abs(ex.x[0] - prob.x0).max() < 1e-12
    # RK4 (global error ~ (ρh)^4/120 ~ 1e-9 relative): the same trajectory between the grid points
    # too, relative to its scale (at T = 0.5 the costate is ~1e4).
    rk = solve_exact(prob, method="rk4")
    ts = np.linspace(0.0, T, 313)
    for a, b in zip(ex.at(ts), rk.at(ts)):
        assert np.abs(a - b).max() < 1e-8 * max(1.0, np.abs(b).max())


@pytest.mark.parametrize("T", [1e3, 1e5])
def test_closed_form_at_long_horizons_costs_the_two_regulators(T):
    # As T grows the optimum splits into the two infinite-horizon regulators, so the cost tends to
    # ½ x0'P_a x0 - ½ xT'P_b xT, P_a the stabilizing root (scipy) and -P_b the reversed pair's; the
    # layers' overlap is below e^-(μT) ~ 0 here, so the two agree to rounding.
    from scipy.linalg import solve_continuous_are

    prob = constant_plant(T)
    A, B, Q, R = prob.at(0.0)
    Pa, Pb = solve_continuous_are(A, B, Q, R), -solve_continuous_are(-A, -B, Q, R)
    ex = solve_exact(prob, points=101)
    limit = 0.5 * prob.x0 @ Pa @ prob.x0 - 0.5 * prob.xT @ Pb @ prob.xT
    assert ex.cost == pytest.approx(limit, rel=1e-12)
    assert ex.terminal_error < 1e-12 and np.abs(ex.x[50]).max() < 1e-12


def test_expm_refuses_what_it_cannot_do():
    with pytest.raises(InvalidArgumentError, match="constant"):
        solve_exact(two_state(5.0), method="expm")
    with pytest.raises(InvalidArgumentError, match="no step"):
        solve_exact(constant_plant(5.0), method="expm", step=0.01)
    with pytest.raises(InvalidArgumentError, match="'auto', 'expm', 'rk4', 'solve_ivp'"):
        solve_exact(constant_plant(5.0), method="RK4")
    # A step asks for RK4, also on a constant problem.
    rk = solve_exact(constant_plant(5.0), step=0.005)
    ex = solve_exact(constant_plant(5.0))
    assert np.abs(rk.x - ex.x).max() < 1e-9


@pytest.mark.parametrize("method", ["rk4", "solve_ivp", "expm"])
def test_solutions_and_problems_pickle(method):
    # The dense output used to be a local closure, so pickle.dumps failed.
    import pickle

    prob = constant_plant(5.0) if method == "expm" else two_state(5.0)
    ex = solve_exact(prob, method=method, points=11)
    back = pickle.loads(pickle.dumps(ex))
    t = np.linspace(0.0, 5.0, 37)
    for a, b in zip(ex.at(t), back.at(t)):
        np.testing.assert_array_equal(a, b)
    p2 = pickle.loads(pickle.dumps(prob))
    assert p2.horizon == prob.horizon and p2.states == prob.states
    np.testing.assert_array_equal(p2.A(t / 5.0), prob.A(t / 5.0))
    np.testing.assert_array_equal(solve_exact(p2, points=11).x, solve_exact(prob, points=11).x)
