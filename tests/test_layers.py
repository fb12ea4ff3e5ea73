import numpy as np
import pytest
from scipy.linalg import solve_continuous_are

from sprl import Problem, initial_regulator, paper_example, terminal_regulator


def test_scalar_closed_forms():
    p = paper_example(epsilon=0.1)
    ka = initial_regulator(p)
    kb = terminal_regulator(p)
    # Roots of P² + 2(1 + 0.2τ)P - 1 = 0 (DOMAIN.md erratum): tolerance is rounding.
    assert ka.K[0, 0] == pytest.approx(np.sqrt(2) - 1, rel=1e-12)
    assert kb.K[0, 0] == pytest.approx(-1.2 - np.sqrt(2.44), rel=1e-12)
    assert kb.P[0, 0] == pytest.approx(-2.76205, abs=1e-5)
    assert kb.K[0, 0] != pytest.approx(-2.414, abs=1e-2)  # the paper's τ = 0 value
    assert ka.closed_loop[0, 0] < 0 < kb.closed_loop[0, 0]


def test_two_state_against_scipy():
    A = lambda t: [[0.0, 1.0], [-1.0 - t, -0.3]]  # noqa: E731
    p = Problem.create(A, [[0.0], [1.0]], np.diag([1.0, 2.0]), [[0.5]], horizon=20, x0=[1, 0], xT=[0, 1])
    ka, kb = initial_regulator(p), terminal_regulator(p)
    A0, A1 = np.array(A(0.0)), np.array(A(1.0))
    B = np.array([[0.0], [1.0]])
    Pa = solve_continuous_are(A0, B, np.diag([1.0, 2.0]), [[0.5]])
    Prev = solve_continuous_are(-A1, -B, np.diag([1.0, 2.0]), [[0.5]])
    np.testing.assert_allclose(ka.P, Pa, rtol=1e-10)
    np.testing.assert_allclose(kb.P, -Prev, rtol=1e-9, atol=1e-12)
    assert np.all(np.linalg.eigvalsh(kb.P) <= 1e-12)
    assert np.all(np.linalg.eigvals(kb.closed_loop).real > 0)


def test_unknown_regulator_name_is_a_typed_error():
    # Was a bare ValueError, though every error sprl raises on purpose is a SprlError.
    from sprl import InvalidArgumentError, SprlError, regulator_from_matrices

    with pytest.raises(InvalidArgumentError, match="'initial' or 'terminal'") as info:
        regulator_from_matrices("middle", [[-1.0]], [[1.0]], [[1.0]], [[1.0]])
    assert isinstance(info.value, SprlError)
