"""Safe expression strings for coefficients, parsed with a whitelist over
Python's :mod:`ast` and never ``eval``-ed.

Allowed: numbers, ``tau``, ``pi``, ``+ - * / **``, unary minus/plus,
parentheses, the functions ``sin cos tan exp log sqrt tanh`` of one argument,
and nested lists that form a matrix, e.g. ``"[[-(1 + 0.2*tau)]]"``.
"""

from __future__ import annotations

import ast
from collections.abc import Callable

import numpy as np

from .errors import ExpressionError

__all__ = ["compile_expression", "MAX_EXPRESSION_LENGTH", "MAX_EXPONENT", "MAX_DEPTH"]

MAX_EXPRESSION_LENGTH = 10_000
#: Largest constant exponent accepted; larger ones are refused before evaluation.
MAX_EXPONENT = 64.0

#: Deepest expression tree accepted: the checks and the evaluation recurse once per level, and a caller's
#: own stack sits below them (a 990-term sum checked, then raised RecursionError when evaluated).
MAX_DEPTH = 200

_FUNCTIONS: dict[str, Callable[[np.ndarray], np.ndarray]] = {
    "sin": np.sin,
    "cos": np.cos,
    "tan": np.tan,
    "exp": np.exp,
    "log": np.log,
    "sqrt": np.sqrt,
    "tanh": np.tanh,
}
_BINOPS = {
    ast.Add: np.add,
    ast.Sub: np.subtract,
    ast.Mult: np.multiply,
    ast.Div: np.divide,
    ast.Pow: np.power,
}


def _allowed(variable: str = "tau") -> str:
    return (
        f"Allowed: numbers, {variable}, pi, + - * / **, parentheses, sin cos tan exp log sqrt tanh, "
        "nested lists; change the expression to use only these"
    )


_ALLOWED = _allowed()


def _fail(source: str, node: ast.AST | None, what: str, variable: str = "tau") -> ExpressionError:
    where = ""
    if node is not None and hasattr(node, "col_offset"):
        seg = ast.get_source_segment(source, node)
        seg = seg if seg is None or len(seg) <= 40 else seg[:40] + "..."
        where = f" at column {node.col_offset + 1}" + (f" ({seg!r})" if seg else "")
    return ExpressionError(f"expression {source[:80]!r}: {what}{where}. {_allowed(variable)}")


def _check(source: str, node: ast.AST, variable: str = "tau") -> None:
    """Rejects every node outside the whitelist, naming the offending token."""
    if isinstance(node, ast.Expression):
        _check(source, node.body, variable)
    elif isinstance(node, (ast.List, ast.Tuple)):
        if not node.elts:
            raise _fail(source, node, "empty list", variable)
        for e in node.elts:
            _check(source, e, variable)
    elif isinstance(node, ast.Constant):
        if isinstance(node.value, bool) or not isinstance(node.value, (int, float)):
            raise _fail(source, node, f"constant {node.value!r} is not a real number", variable)
    elif isinstance(node, ast.Name):
        if node.id not in (variable, "pi"):
            name = node.id if len(node.id) <= 40 else node.id[:40] + "..."
            raise _fail(source, node, f"name {name!r} is not allowed (only {variable} and pi)", variable)
    elif isinstance(node, ast.BinOp):
        if type(node.op) not in _BINOPS:
            raise _fail(source, node, f"operator {type(node.op).__name__} is not allowed", variable)
        if isinstance(node.op, ast.Pow):
            exponent = node.right
            if isinstance(exponent, ast.UnaryOp) and isinstance(exponent.operand, ast.Constant):
                exponent = exponent.operand
            if isinstance(exponent, ast.Constant) and isinstance(exponent.value, (int, float)):
                if abs(exponent.value) > MAX_EXPONENT:
                    raise _fail(source, node, f"exponent {exponent.value!r} exceeds {MAX_EXPONENT:g}", variable)
            elif isinstance(exponent, ast.BinOp) and isinstance(exponent.op, ast.Pow):
                raise _fail(source, node, "nested powers (a**b**c) are not allowed", variable)
        _check(source, node.left, variable)
        _check(source, node.right, variable)
    elif isinstance(node, ast.UnaryOp):
        if not isinstance(node.op, (ast.USub, ast.UAdd)):
            raise _fail(source, node, f"unary operator {type(node.op).__name__} is not allowed", variable)
        _check(source, node.operand, variable)
    elif isinstance(node, ast.Call):
        if not isinstance(node.func, ast.Name):
            raise _fail(source, node.func, "only plain function calls are allowed (no attribute access)", variable)
        if node.func.id not in _FUNCTIONS:
            raise _fail(source, node.func, f"function {node.func.id!r} is not allowed", variable)
        if len(node.args) != 1 or node.keywords:
            raise _fail(source, node, f"{node.func.id} takes exactly one positional argument", variable)
        _check(source, node.args[0], variable)
    elif isinstance(node, ast.Attribute):
        raise _fail(source, node, f"attribute access '.{node.attr}' is not allowed", variable)
    elif isinstance(node, ast.Subscript):
        raise _fail(source, node, "subscripts are not allowed", variable)
    else:
        raise _fail(source, node, f"{type(node).__name__} is not allowed", variable)


def _depth(tree: ast.AST) -> int:
    """The tree's depth, without recursion (so it is safe on any tree the parser returns)."""
    deepest, stack = 0, [(tree, 1)]
    while stack:
        node, level = stack.pop()
        deepest = max(deepest, level)
        stack.extend((child, level + 1) for child in ast.iter_child_nodes(node))
    return deepest


def _evaluate(node: ast.AST, tau: np.ndarray):
    if isinstance(node, ast.Expression):
        return _evaluate(node.body, tau)
    if isinstance(node, (ast.List, ast.Tuple)):
        return [_evaluate(e, tau) for e in node.elts]
    if isinstance(node, ast.Constant):
        return np.full_like(tau, float(node.value))
    if isinstance(node, ast.Name):  # the checked variable, or pi
        return np.full_like(tau, np.pi) if node.id == "pi" else tau
    if isinstance(node, ast.BinOp):
        left, right = _evaluate(node.left, tau), _evaluate(node.right, tau)
        if isinstance(left, list) or isinstance(right, list):
            raise ExpressionError("arithmetic on lists is not allowed; write each matrix entry")
        return _BINOPS[type(node.op)](left, right)
    if isinstance(node, ast.UnaryOp):
        val = _evaluate(node.operand, tau)
        if isinstance(val, list):
            raise ExpressionError("arithmetic on lists is not allowed; write each matrix entry")
        return -val if isinstance(node.op, ast.USub) else val
    if isinstance(node, ast.Call):
        arg = _evaluate(node.args[0], tau)
        if isinstance(arg, list):
            raise ExpressionError("functions apply to scalars, not lists")
        return _FUNCTIONS[node.func.id](arg)
    raise ExpressionError(f"unexpected node {type(node).__name__}")  # unreachable after _check


def compile_expression(source: str, *, variable: str = "tau") -> Callable[[np.ndarray], np.ndarray]:
    """Compiles a whitelisted expression of ``tau`` into a vectorized function.

    Parameters
    ----------
    source : str
        e.g. ``"[[-(1 + 0.2*tau)]]"`` or ``"1 + 0.5*tau"`` (a scalar is a 1 × 1 matrix).
    variable : {"tau", "t"}
        The name of the expression's variable: ``tau`` (normalized time) or
        ``t`` (physical time).

    Returns
    -------
    callable
        ``f(tau)`` with ``tau`` of shape ``(k,)`` returning shape ``(k, rows, cols)``.

    Raises
    ------
    ExpressionError
        On syntax errors or anything outside the whitelist, naming the token.
    """
    if not isinstance(source, str):
        raise ExpressionError(f"an expression must be a string, got {type(source).__name__}")
    if len(source) > MAX_EXPRESSION_LENGTH:
        raise ExpressionError(f"expression is longer than {MAX_EXPRESSION_LENGTH} characters")
    try:
        tree = ast.parse(source.strip(), mode="eval")
    except SyntaxError as exc:
        raise ExpressionError(
            f"expression {source[:80]!r} is not valid syntax: {exc.msg}. {_allowed(variable)}"
        ) from None
    except (ValueError, RecursionError, MemoryError) as exc:
        raise ExpressionError(f"expression {source[:80]!r} cannot be parsed: {exc}. {_allowed(variable)}") from None
    if variable not in ("tau", "t"):
        raise ExpressionError(f"the expression variable must be 'tau' or 't', got {variable!r}")
    if _depth(tree) > MAX_DEPTH:
        raise ExpressionError(
            f"expression {source[:80]!r} is nested more than {MAX_DEPTH} levels deep (a long chain of + or * "
            "nests one level per term); simplify it, or use a coefficient table"
        )
    try:
        _check(source.strip(), tree, variable)
    except RecursionError:
        raise ExpressionError(f"expression {source[:80]!r} is nested too deeply; simplify it") from None

    def f(tau: np.ndarray) -> np.ndarray:
        tau = np.atleast_1d(np.asarray(tau, dtype=float))
        with np.errstate(all="ignore"):
            val = _evaluate(tree, tau)
        try:
            arr = np.asarray(val, dtype=float)
        except ValueError:
            raise ExpressionError(f"expression {source[:80]!r}: rows of the matrix differ in length") from None
        if arr.ndim == 1:  # a scalar expression
            arr = arr[:, None, None]
        elif arr.ndim == 2:  # a flat list is a column vector
            arr = arr.T[:, :, None]
        elif arr.ndim == 3:
            arr = np.moveaxis(arr, 2, 0)
        else:
            raise ExpressionError(f"expression {source[:80]!r}: nest lists at most two deep (a matrix)")
        return arr

    return f
