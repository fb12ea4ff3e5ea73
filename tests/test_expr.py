import numpy as np
import pytest

from sprl import ExpressionError, compile_expression


def test_matrix_expression_values():
    f = compile_expression("[[-(1 + 0.2*tau), sin(pi*tau)], [exp(tau)**2, sqrt(4)]]")
    tau = np.array([0.0, 0.5, 1.0])
    out = f(tau)
    assert out.shape == (3, 2, 2)
    np.testing.assert_allclose(out[:, 0, 0], -(1 + 0.2 * tau), rtol=0, atol=1e-15)
    np.testing.assert_allclose(out[:, 0, 1], np.sin(np.pi * tau), atol=1e-15)
    np.testing.assert_allclose(out[:, 1, 0], np.exp(tau) ** 2, rtol=1e-15)


def test_scalar_expression_is_1x1():
    assert compile_expression("1 + 0.5*tau")(np.array([1.0])).shape == (1, 1, 1)


@pytest.mark.parametrize(
    "source, token",
    [
        ("__import__('os').system('true')", "__import__"),
        ("tau.__class__", "__class__"),
        ("[[open('x')]]", "open"),
        ("(lambda: 1)()", "Lambda"),
        ("2 ** 1000", "exponent"),
        ("x + 1", "'x'"),
        ("[[1 if tau else 2]]", "IfExp"),
        ("'abc'", "not a real number"),
        ("tau[0]", "subscript"),
        ("sin(tau, tau)", "one positional"),
        ("1 +", "syntax"),
    ],
)
def test_forbidden_constructs_name_the_token(source, token):
    with pytest.raises(ExpressionError, match=None) as info:
        compile_expression(source)
    assert token.lower() in str(info.value).lower()
    assert isinstance(info.value, ValueError)
