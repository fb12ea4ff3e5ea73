"""Property-based fuzzing of the problem-file grammar and the option API
(hypothesis, derandomized so CI is deterministic; failures shrink to the
smallest file).

Every generated file either solves with finite results or raises a typed
``SprlError`` whose message names the offending key. Values come from the
edges: 0, -0, subnormals, ±1e308, nan, ±inf, integers of 1 to 400 digits,
booleans, strings, empty, ragged and nested lists, long strings.
"""

from __future__ import annotations

import math
import re

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import sprl
from sprl.learning import LearningOptions
from sprl.problem_file import parse_problem
from sprl.summary import solve_problem

EDGE_FLOATS = st.sampled_from(
    [
        0.0,
        -0.0,
        5e-324,
        2.2e-308,
        1e-300,
        1e308,
        -1e308,
        math.nan,
        math.inf,
        -math.inf,
        1e-12,
        1e12,
        -1.0,
        0.5,
        1.0,
        10.0,
    ]
)
BIG_INTS = st.integers(1, 400).map(lambda d: int("9" * d))
SCALARS = st.one_of(
    EDGE_FLOATS,
    st.integers(-10, 10),
    BIG_INTS,
    st.booleans(),
    st.sampled_from(["", "10", "tau", "x" * 2000, "[[-1]]", "nan"]),
)
MATRIX_LIKE = st.one_of(
    SCALARS,
    st.lists(SCALARS, max_size=3),
    st.lists(st.lists(SCALARS, min_size=1, max_size=3), max_size=3),  # possibly ragged
    st.just([]),
    st.just([[]]),
    st.just([[[1.0]]]),
)
COEFFICIENT = st.one_of(
    MATRIX_LIKE,
    st.sampled_from(
        [
            "[[-1 - tau]]",
            "[[sin(3*tau)]]",
            "[[1/(tau - 0.5)]]",
            "[[tan(pi*tau)]]",
            "[[tau**400]]",
            "__import__('os')",
            "[[-1]] + [[1]]",
            "[[" + "*".join(["2"] * 50) + "]]",
        ]
    ),
    st.fixed_dictionaries({"polynomial": st.lists(MATRIX_LIKE, max_size=3)}),
    st.fixed_dictionaries(
        {"tau": st.lists(SCALARS, max_size=4), "values": st.lists(MATRIX_LIKE, max_size=4)},
        optional={"kind": st.sampled_from(["cubic", "linear", "previous", "spline", 3])},
    ),
)
LEARNING_KEYS = [
    "window",
    "max_window",
    "max_error",
    "drift",
    "interval",
    "substeps",
    "sines",
    "amplitude",
    "max_frequency",
    "seed",
    "tol",
    "max_iter",
    "rank_rtol",
    "row_margin",
    "estimator",
    "probe",
    "min_frequency",
    "max_growth",
    "measurement_noise",
    "bogus",
]


@st.composite
def problem_files(draw):
    data = {}
    if draw(st.booleans()):
        data["epsilon"] = draw(st.one_of(SCALARS, st.just(0.1)))
    else:
        data["horizon"] = draw(st.one_of(SCALARS, st.just(10.0)))
    data["x0"] = draw(st.one_of(MATRIX_LIKE, st.just([0.5])))
    data["xT"] = draw(st.one_of(MATRIX_LIKE, st.just([0.9])))
    if draw(st.booleans()):
        data["time"] = draw(st.one_of(SCALARS, st.sampled_from(["normalized", "physical"])))
    coeffs = {
        k: draw(st.one_of(COEFFICIENT, st.just(default)))
        for k, default in (("A", [[-1.0]]), ("B", [[1.0]]), ("Q", [[1.0]]), ("R", [[1.0]]))
    }
    if draw(st.booleans()):
        coeffs[draw(st.sampled_from(["C", "a", ""]))] = 1
    data["coefficients"] = draw(st.one_of(st.just(coeffs), st.just(coeffs), SCALARS))
    if draw(st.booleans()):
        keys = draw(st.lists(st.sampled_from(LEARNING_KEYS), max_size=3, unique=True))
        data["learning"] = {k: draw(SCALARS) for k in keys}
    return data


def keys_of(data) -> set[str]:
    out = set()
    if isinstance(data, dict):
        for k, v in data.items():
            out.add(str(k))
            out |= keys_of(v)
    return out


@settings(
    max_examples=300,
    deadline=None,
    derandomize=True,
    database=None,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large],
)
@given(problem_files())
def test_every_problem_file_solves_finitely_or_names_the_key(data):
    try:
        pf = parse_problem(data, path="fuzz.toml")
    except sprl.SprlError as exc:
        msg = str(exc)
        named = keys_of(data) | {
            "A",
            "B",
            "Q",
            "R",
            "x0",
            "xT",
            "horizon",
            "epsilon",
            "coefficients",
            "learning",
            "tau",
            "expression",
            "time",
        }
        # As whole words: "A" must not be found inside "Assumption" (issue 25).
        assert any(k and re.search(rf"(?<![A-Za-z0-9_]){re.escape(k)}(?![A-Za-z0-9_])", msg) for k in named), msg
        assert len(msg) <= sprl.errors.MAX_MESSAGE
        return
    try:
        with np.errstate(all="raise"):
            out = solve_problem(pf.problem, options=pf.learning, learning=False, points=11)
    except sprl.SprlError:
        return
    except FloatingPointError:  # numpy overflow inside a solve that then stays typed is fine only if it raises
        pytest.fail("a floating-point exception escaped as a non-sprl error")
    for value in (
        out["optimal"]["cost"],
        *np.ravel(out["optimal"]["x"]),
        *(m["cost"] for m in out["composite"].values()),
    ):
        assert math.isfinite(value)


@settings(max_examples=300, deadline=None, derandomize=True, database=None)
@given(st.dictionaries(st.sampled_from(LEARNING_KEYS[:-1]), SCALARS, max_size=4))
def test_learning_options_are_checked_by_name(kw):
    try:
        LearningOptions(**kw)
    except sprl.InvalidArgumentError as exc:
        assert any(re.search(rf"(?<![A-Za-z0-9_]){re.escape(k)}(?![A-Za-z0-9_])", str(exc)) for k in kw), (kw, str(exc))
