"""A study's grammar: the parsed study, its grid of points and each run's seed, and the columns of its table."""

from __future__ import annotations

import itertools
import json
import math
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from .. import _core
from ..composite import FORMS, as_order
from ..errors import InvalidArgumentError, ProblemFileError, SprlError
from ..learning import LearningOptions
from ..problem_file import parse_problem, read_toml

#: Axes that change the problem rather than the learning options.
PROBLEM_AXES = ("epsilon", "horizon")

_FORMS = tuple(FORMS)

#: The most runs a study's grid may hold (checked before the grid is expanded).
MAX_RUNS = 1_000_000


@dataclass(frozen=True)
class Study:
    """A parsed study: the base problem's TOML data, the axes, and the outputs.

    Attributes
    ----------
    problem : dict
        The base problem file's parsed TOML (small and picklable: workers parse it themselves).
    axes : dict of str to tuple
        Axis values, in the file's order; the grid is their Cartesian product.
    forms : tuple of str
        Composite forms run per grid point.
    orders : tuple of int
        The composites' orders: ``(1,)``, or ``(1, 2)`` to add the second-order composites of the forms
        that have one (columns ``{source}_{form}_order2_*``).
    learning : bool
    plot : tuple of str
        Axes to draw the errors against (besides ε).
    seed : int
        Root of the runs' seeds (``SeedSequence``) when there is no ``seed`` axis.

    Examples
    --------
    >>> import sprl
    >>> mass = {"horizon": 10.0, "x0": [0.5], "xT": [0.9],
    ...         "coefficients": {"A": "[[-(1 + 0.2*tau)]]", "B": [[1.0]], "Q": [[1.0]], "R": [[1.0]]}}
    >>> study = sprl.Study(mass, {"epsilon": (0.2, 0.1), "seed": (0, 1)}, forms=("feedback",))
    >>> len(sprl.sweep(study, inline=True).rows)
    4
    """

    problem: dict
    axes: dict
    forms: tuple = ("feedback", "replanned")
    learning: bool = True
    plot: tuple = ()
    seed: int = 0
    path: str | None = None
    orders: tuple = (1,)

    def __post_init__(self):
        orders = self.orders
        if not isinstance(orders, (list, tuple)) or not orders or 1 not in orders:
            raise InvalidArgumentError(f"[outputs] orders must be a list holding 1, and 2 if wanted, got {orders!r}")
        object.__setattr__(self, "orders", tuple(sorted({as_order(o) for o in orders})))

    def composites(self, sources: tuple) -> dict:
        """The composites of each run by key: ``{source}_{form}`` and, with order 2, ``{source}_{form}_order2``
        for the forms that have a second order."""
        out = {f"{src}_{form}": (src, form) for src in sources for form in self.forms}
        if 2 in self.orders:
            for src in sources:
                out.update({f"{src}_{f}_order2": (src, f, 2) for f in self.forms if f in _core.SECOND_ORDER_FORMS})
        return out

    @property
    def size(self) -> int:
        return math.prod(len(v) for v in self.axes.values())


def _check_value(name: str, value: Any) -> None:
    """An axis value is a number, a string or a boolean (a TOML scalar; no dates, arrays or tables);
    a seed an integer >= 0 and epsilon or horizon a number > 0."""
    ok = isinstance(value, (bool, int, float, str))
    if name == "seed":
        ok = isinstance(value, int) and not isinstance(value, bool) and value >= 0
    elif name in PROBLEM_AXES:
        ok = isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value) and value > 0
    if not ok:
        what = {"seed": "an integer >= 0"}.get(
            name, "a number > 0" if name in PROBLEM_AXES else "a number, string or boolean"
        )
        raise InvalidArgumentError(f"[axes] {name}: each value must be {what}, got {value!r}")


def _values(name: str, spec: Any) -> tuple:
    if isinstance(spec, list):
        if not spec:
            raise InvalidArgumentError(f"[axes] {name} is empty; give at least one value")
        for v in spec:
            _check_value(name, v)
        return tuple(spec)
    if isinstance(spec, Mapping):
        if set(spec) <= {"start", "stop", "num", "scale"} and {"start", "stop", "num"} <= set(spec):
            num = spec["num"]
            if isinstance(num, bool) or not isinstance(num, int) or not 1 <= num <= 100_000:
                raise InvalidArgumentError(f"[axes] {name}.num must be an integer in [1, 100000], got {num!r}")
            start, stop = float(spec["start"]), float(spec["stop"])
            if spec.get("scale", "linear") == "log":
                if not (start > 0 and stop > 0):
                    raise InvalidArgumentError(f"[axes] {name}: a log range needs start, stop > 0")
                return tuple(float(v) for v in np.geomspace(start, stop, num))
            if spec.get("scale", "linear") != "linear":
                raise InvalidArgumentError(f"[axes] {name}.scale must be 'linear' or 'log'")
            return tuple(float(v) for v in np.linspace(start, stop, num))
        if set(spec) <= {"start", "stop", "step"} and {"start", "stop"} <= set(spec):
            vals = (spec["start"], spec["stop"], spec.get("step", 1))
            if not all(isinstance(v, int) and not isinstance(v, bool) for v in vals) or vals[2] == 0:
                raise InvalidArgumentError(f"[axes] {name}: an integer range needs integer start, stop, step != 0")
            out = tuple(range(*vals))
            if not out or len(out) > 100_000:
                raise InvalidArgumentError(f"[axes] {name}: the range has {len(out)} values; give 1 to 100000")
            return out
    raise InvalidArgumentError(
        f"[axes] {name} must be a list, {{start, stop, num[, scale]}} or {{start, stop[, step]}}; got {spec!r}"
    )


def parse_study(data: Mapping[str, Any], *, base: Path | None = None, path: str | None = None) -> Study:
    """A :class:`Study` from parsed TOML (see the module docstring for the keys).

    Raises
    ------
    ProblemFileError, InvalidArgumentError
        Naming the key.
    """
    unknown = set(data) - {"problem", "axes", "outputs", "seed"}
    if unknown:
        raise ProblemFileError(f"unknown study keys {sorted(unknown)}; allowed: axes, outputs, problem, seed")
    spec = data.get("problem")
    base = base or Path.cwd()
    if isinstance(spec, str):
        ppath = (base / spec) if not Path(spec).is_absolute() else Path(spec)
        try:
            problem = read_toml(ppath, "problem file")
        except ProblemFileError as exc:
            raise ProblemFileError(f"study: {exc}") from None
    elif isinstance(spec, Mapping):
        problem = dict(spec)
    else:
        raise ProblemFileError("study: 'problem' must be a problem file's path or an inline [problem] table")
    parse_problem(problem, path=str(spec) if isinstance(spec, str) else "[problem]")  # fail early, in the client
    axes_spec = data.get("axes")
    if not isinstance(axes_spec, Mapping) or not axes_spec:
        raise ProblemFileError("study: needs an [axes] table with at least one axis")
    learning_keys = {f.name for f in LearningOptions.__dataclass_fields__.values()}
    axes = {}
    for name, spec_values in axes_spec.items():
        if name not in PROBLEM_AXES and name not in learning_keys:
            raise InvalidArgumentError(f"[axes] {name!r} is not an axis: use epsilon, horizon or a [learning] key")
        axes[name] = _values(name, spec_values)
    if "epsilon" in axes and "horizon" in axes:
        raise InvalidArgumentError("[axes] give epsilon or horizon, not both")
    runs = math.prod(len(v) for v in axes.values())
    if runs > MAX_RUNS:
        raise InvalidArgumentError(
            f"[axes] the grid has {runs:.3g} runs, above the {MAX_RUNS:,} a study may hold; use fewer values "
            "or split it into studies"
        )
    outputs = data.get("outputs", {})
    if not isinstance(outputs, Mapping):
        raise ProblemFileError("study: [outputs] must be a table")
    unknown = set(outputs) - {"forms", "learning", "plot", "orders"}
    if unknown:
        raise ProblemFileError(f"unknown [outputs] keys {sorted(unknown)}; allowed: forms, learning, plot, orders")
    forms = outputs.get("forms", ("feedback", "replanned"))
    if not isinstance(forms, (list, tuple)) or not forms or any(f not in _FORMS for f in forms):
        raise InvalidArgumentError(f"[outputs] forms must be a non-empty list of {_FORMS}, got {forms!r}")
    forms = tuple(forms)
    plot = outputs.get("plot", ())
    if not isinstance(plot, (list, tuple)) or not all(isinstance(a, str) for a in plot):
        raise InvalidArgumentError(f"[outputs] plot must be a list of axis names, got {plot!r}")
    plot = tuple(plot)
    for a in plot:
        if a not in axes:
            raise InvalidArgumentError(f"[outputs] plot names {a!r}, which is not an axis of the study")
    learning = outputs.get("learning", True)
    if not isinstance(learning, bool):
        raise InvalidArgumentError(f"[outputs] learning must be true or false, got {learning!r}")
    seed = data.get("seed", 0)
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise InvalidArgumentError(f"study seed must be an integer >= 0, got {seed!r}")
    orders = outputs.get("orders", [1])
    if isinstance(orders, list) and 2 in orders and not set(forms) & set(_core.SECOND_ORDER_FORMS):
        raise InvalidArgumentError(
            f"[outputs] orders asks for order 2, which none of the forms {forms} has; add one of "
            f"{_core.SECOND_ORDER_FORMS}"
        )
    return Study(problem, axes, forms, learning, plot, seed, path, orders)


def load_study(path: str | Path) -> Study:
    """Reads a study file (TOML, parsed, never evaluated)."""
    p = Path(path)
    data = read_toml(p, "study file")
    try:
        return parse_study(data, base=p.resolve().parent, path=str(p))
    except SprlError as exc:
        raise type(exc)(f"{p}: {exc}") from None


def grid_points(study: Study) -> list[dict]:
    """The grid, one dict of axis values per run, in a fixed order (the last axis fastest)."""
    names = list(study.axes)
    return [dict(zip(names, combo)) for combo in itertools.product(*(study.axes[n] for n in names))]


def point_key(point: Mapping[str, Any]) -> str:
    return json.dumps(point, sort_keys=True)


def seed_of_run(study_seed: int, index: int, size: int) -> int:
    """The exploration seed of run ``index`` of ``size`` (independent of scheduling)."""
    child = (
        np.random.SeedSequence(study_seed).spawn(size)[index]
        if size <= 4096
        else np.random.SeedSequence([study_seed, index])
    )
    return int(child.generate_state(1)[0] & 0x7FFFFFFF)


#: A composite that could not be built: its ``{key}_refused`` column holds the typed error (``Type: message``).
REFUSED = "_refused"


def columns(study: Study) -> list[str]:
    """The fixed column order of ``runs.csv``."""
    cols = ["index", "key", *study.axes, "run_seed", "error_type", "error_message", "model_Ka", "model_Kb"]
    if study.learning:
        cols += [
            "learned_Ka",
            "learned_Kb",
            "error_Ka",
            "error_Kb",
            "estimate_Ka",
            "estimate_Kb",
            "covered",
            "window_a",
            "window_b",
        ]
    for key, spec in study.composites(("model", "learned") if study.learning else ("model",)).items():
        cols += [f"{key}_{m}" for m in ("state_error", "control_error", "terminal_error", "cost_gap")]
        if len(spec) == 3:
            cols.append(f"{key}{REFUSED}")  # why a second-order composite could not be built, if it could not
    cols += ["seconds_exact", "seconds_learning", "seconds_total"]
    return cols
