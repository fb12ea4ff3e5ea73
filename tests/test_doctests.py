"""The Examples sections of the public docstrings run as doctests (the API reference shows them).

Each module's examples run against the installed package, with ``ELLIPSIS`` and
``NORMALIZE_WHITESPACE`` only (printed numbers are rounded in the examples themselves, so no float
tolerance is needed here).
"""

import doctest
import importlib
import inspect

import pytest

import sprl

MODULES = [
    "problem",
    "plant",
    "coefficients",
    "layers",
    "riccati",
    "exact",
    "composite",
    "learning",
    "problem_file",
    "sweep",
    "summary",
    "expr",
    "plotting",
    "display",
]

# the public entry points the API reference documents: each shows an example
DOCUMENTED = [
    "Problem",
    "Problem.create",
    "paper_example",
    "Plant.from_matrices",
    "Plant.from_function",
    "Plant.from_statespace",
    "solve_exact",
    "solve_bvp_reference",
    "lqr",
    "initial_regulator",
    "terminal_regulator",
    "CompositeGains",
    "simulate_composite",
    "Controller",
    "compare",
    "learn_regulators",
    "learn_regulator",
    "learn_from_recorded",
    "learn_regulators_from_recorded",
    "rows_from_samples",
    "explore",
    "parse_problem",
    "load_problem",
    "sweep",
    "Study",
]


@pytest.mark.parametrize("name", MODULES)
def test_examples_run(name):
    module = importlib.import_module(f"sprl.{name}")
    finder = doctest.DocTestFinder(exclude_empty=True)
    runner = doctest.DocTestRunner(optionflags=doctest.ELLIPSIS | doctest.NORMALIZE_WHITESPACE)
    tests = [t for t in finder.find(module, module.__name__, globs={}) if t.examples]
    for test in tests:
        runner.run(test)
    result = runner.summarize(verbose=False)
    assert result.failed == 0, f"{result.failed} of {result.attempted} examples in sprl.{name} failed (output above)"


@pytest.mark.parametrize("qualname", DOCUMENTED)
def test_public_entry_points_have_examples(qualname):
    obj = sprl
    for part in qualname.split("."):
        obj = getattr(obj, part)
    doc = inspect.getdoc(obj) or ""
    assert "Examples\n--------" in doc and ">>> " in doc, f"sprl.{qualname} has no Examples section"
