import numpy as np
import pytest

from sprl import (
    AssumptionError,
    InvalidArgumentError,
    InvalidProblemError,
    NonFiniteError,
    NotPositiveDefiniteError,
    Problem,
    ProblemFileError,
    ShapeError,
    load_problem,
    paper_example,
)

PAPER_TOML = """
horizon = 10.0
x0 = [0.5]
xT = [0.9]

[coefficients]
A = "[[-(1 + 0.2*tau)]]"
B = [[1.0]]
Q = [[1.0]]
R = "[[1 + 0.5*tau]]"

[learning]
window = 2.0
seed = 3
"""


def test_paper_example_fields():
    p = paper_example(epsilon=0.1)
    assert p.horizon == pytest.approx(10.0) and p.epsilon == pytest.approx(0.1)
    assert p.states == 1 and p.inputs == 1
    assert p.A(1.0)[0, 0] == pytest.approx(-1.2)


def test_toml_roundtrip(tmp_path):
    f = tmp_path / "p.toml"
    f.write_text(PAPER_TOML)
    pf = load_problem(f)
    assert pf.problem.R(1.0)[0, 0] == pytest.approx(1.5, abs=1e-13)
    assert pf.learning.seed == 3 and pf.learning.window == 2.0


@pytest.mark.parametrize(
    "patch, exc",
    [
        (("horizon = 10.0", "horizon = 0.0"), InvalidArgumentError),
        (("x0 = [0.5]", "x0 = [0.5, 1.0]"), ShapeError),
        (('R = "[[1 + 0.5*tau]]"', 'R = "[[0.5 - tau]]"'), NotPositiveDefiniteError),
        (('A = "[[-(1 + 0.2*tau)]]"', 'A = "[[__import__(1)]]"'), InvalidProblemError),
        (("[learning]", "[learnin]"), ProblemFileError),
        (("seed = 3", "sed = 3"), ProblemFileError),
        (("horizon = 10.0", "horizon = [1"), ProblemFileError),
    ],
)
def test_bad_files_raise_typed_errors(tmp_path, patch, exc):
    f = tmp_path / "bad.toml"
    f.write_text(PAPER_TOML.replace(*patch))
    with pytest.raises(exc):
        load_problem(f)


def test_validation_errors():
    with pytest.raises(ShapeError):
        Problem.create([[1.0, 0.0]], [[1.0]], [[1.0]], [[1.0]], horizon=1, x0=[0], xT=[0])
    with pytest.raises(NonFiniteError):
        Problem.create([[np.nan]], [[1.0]], [[1.0]], [[1.0]], horizon=1, x0=[0], xT=[0])
    with pytest.raises(InvalidArgumentError, match="symmetric"):
        Problem.create(
            np.zeros((2, 2)), np.eye(2), [[1.0, 1.0], [0.0, 1.0]], np.eye(2), horizon=1, x0=[0, 0], xT=[0, 0]
        )
    # Hamiltonian eigenvalues on the imaginary axis: A = 0, Q = 0.
    with pytest.raises(AssumptionError, match="imaginary"):
        Problem.create([[0.0]], [[1.0]], [[0.0]], [[1.0]], horizon=5, x0=[1], xT=[0])
    # Not stabilizable: an unstable mode the input cannot reach.
    with pytest.raises(AssumptionError, match="stabilizable"):
        Problem.create([[1.0, 0.0], [0.0, -1.0]], [[0.0], [1.0]], np.eye(2), [[1.0]], horizon=5, x0=[1, 1], xT=[0, 0])


def _pbh_every_eigenvalue(A, B, rtol=1e-9):
    """The PBH test at every eigenvalue with Re λ >= 0 (the O(n⁴) form check_stabilizable prunes)."""
    n = A.shape[0]
    for lam in np.linalg.eigvals(A):
        if lam.real >= -rtol * max(1.0, abs(lam)):
            s = np.linalg.svd(np.hstack([A - lam * np.eye(n), B]), compute_uv=False)
            if s[-1] <= rtol * max(s[0], 1.0):
                return complex(lam)
    return None


@pytest.mark.parametrize("seed", range(40))
def test_the_pruned_pbh_test_decides_as_the_full_one(seed):
    # A pair with k modes the input cannot move (stable or not, some repeated), hidden by a random rotation;
    # check_stabilizable tests only the staircase's candidates and must refuse exactly when the full test
    # does, naming one of the full test's eigenvalues (to the 6 digits it prints).
    from sprl.riccati import check_stabilizable

    rng = np.random.default_rng(seed)
    n, m = int(rng.integers(2, 13)), int(rng.integers(1, 4))
    k = int(rng.integers(0, n))
    reached = n - k
    A = np.zeros((n, n))
    A[:reached, :reached] = rng.standard_normal((reached, reached))
    A[:reached, reached:] = rng.standard_normal((reached, k))
    hidden = rng.choice([-2.0, -0.5, 0.0, 0.7, 1.5], size=k)
    A[reached:, reached:] = np.diag(hidden) + np.triu(rng.standard_normal((k, k)), 1) * (seed % 2)
    B = np.vstack([rng.standard_normal((reached, m)), np.zeros((k, m))])
    U = np.linalg.qr(rng.standard_normal((n, n)))[0]
    A, B = U @ A @ U.T, U @ B
    refused = _pbh_every_eigenvalue(A, B)
    if refused is None:
        check_stabilizable(A, B, "the pair")
    else:
        with pytest.raises(AssumptionError, match="not stabilizable") as info:
            check_stabilizable(A, B, "the pair")
        named = complex(str(info.value).split("eigenvalue ")[1].split(" cannot")[0])
        unstable = [lam for lam in np.linalg.eigvals(A) if lam.real >= -1e-9 * max(1.0, abs(lam))]
        assert min(abs(named - lam) for lam in unstable) <= 1e-5 * max(1.0, abs(named))
