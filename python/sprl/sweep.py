"""Studies: a grid of independent runs (``sprl sweep``), on Dask.

A study file names a base problem, the axes of the grid and what to compute
per run::

    problem = "examples/paper.toml"   # relative to the study file; or an inline [problem] table
    [axes]
    epsilon = [0.5, 0.2, 0.1]          # or horizon; lists, or {start, stop, num, scale = "log"}
    seed = [0, 1, 2, 3]                # or {start = 0, stop = 4}; any [learning] key too
    [outputs]
    forms = ["feedback", "replanned"]  # composite forms to run (model-based and learned)
    learning = true                    # learn the gains (false: model-based only)
    plot = ["window"]                  # error against these axes, besides epsilon

Each run is a pure function of its grid point: the seed of a run without a
``seed`` axis comes from ``numpy.random.SeedSequence(study_seed).spawn``,
indexed by its place in the full grid, so results do not depend on the
scheduling, the number of workers or resumption. A run that raises a typed
sprl error is a row with the error's type and message.

Outputs (in ``--out``):

* ``runs.csv``: one row per run, appended as runs complete, so an
  interrupted study loses only the runs in flight; a rerun skips the runs
  already there (keyed by grid point). CSV rather than Parquet: rows are
  flat scalars, appending needs no rewrite (resumption), and it adds no
  dependency; gains are JSON in their cells.
* ``summary.csv``: mean, standard deviation and count per grid point over
  the ``seed`` axis.
* ``error_vs_epsilon.png`` (with an ``epsilon`` or ``horizon`` axis): the
  composites' state error against ε, mean and a band of ±1 standard
  deviation over seeds, with fitted slopes and their 95 % intervals; and
  ``error_vs_<axis>.png`` for each ``plot`` axis.

The engine is Dask distributed: a ``LocalCluster`` of single-threaded worker
processes sized to the machine by default, or an existing cluster by its
scheduler address. ``inline=True`` runs in this process (no Dask).
"""

from __future__ import annotations

import csv
import itertools
import json
import math
import os
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from .composite import FORMS
from .errors import InvalidArgumentError, ProblemFileError, SprlError
from .learning import LearningOptions
from .pipeline import run_problem
from .plotting import new_figure
from .problem_file import parse_problem, read_toml

__all__ = ["Study", "SweepResult", "load_study", "parse_study", "sweep", "grid_points", "run_point"]

#: Axes that change the problem rather than the learning options.
PROBLEM_AXES = ("epsilon", "horizon")

#: Environment of the workers: one BLAS and faer thread each, so workers do not oversubscribe cores.
SINGLE_THREAD_ENV = {
    "OPENBLAS_NUM_THREADS": "1",
    "OMP_NUM_THREADS": "1",
    "MKL_NUM_THREADS": "1",
    "RAYON_NUM_THREADS": "1",
}

_FORMS = tuple(FORMS)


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

    @property
    def size(self) -> int:
        return math.prod(len(v) for v in self.axes.values())


@dataclass(frozen=True)
class SweepResult:
    """What a study produced: every row (including those resumed from ``out``), the summary rows,
    the files written and the wall time."""

    rows: list
    summary: list
    files: dict = field(default_factory=dict)
    seconds: float = 0.0
    skipped: int = 0


def _values(name: str, spec: Any) -> tuple:
    if isinstance(spec, list):
        if not spec:
            raise InvalidArgumentError(f"[axes] {name} is empty; give at least one value")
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
    outputs = data.get("outputs", {})
    if not isinstance(outputs, Mapping):
        raise ProblemFileError("study: [outputs] must be a table")
    unknown = set(outputs) - {"forms", "learning", "plot"}
    if unknown:
        raise ProblemFileError(f"unknown [outputs] keys {sorted(unknown)}; allowed: forms, learning, plot")
    forms = tuple(outputs.get("forms", ("feedback", "replanned")))
    bad = [f for f in forms if f not in _FORMS]
    if bad or not forms:
        raise InvalidArgumentError(f"[outputs] forms must be a non-empty list of {_FORMS}, got {list(forms)}")
    plot = tuple(outputs.get("plot", ()))
    for a in plot:
        if a not in axes:
            raise InvalidArgumentError(f"[outputs] plot names {a!r}, which is not an axis of the study")
    learning = outputs.get("learning", True)
    if not isinstance(learning, bool):
        raise InvalidArgumentError(f"[outputs] learning must be true or false, got {learning!r}")
    seed = data.get("seed", 0)
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise InvalidArgumentError(f"study seed must be an integer >= 0, got {seed!r}")
    return Study(problem, axes, forms, learning, plot, seed, path)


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


def _key(point: Mapping[str, Any]) -> str:
    return json.dumps(point, sort_keys=True)


def _run_seed(study_seed: int, index: int, size: int) -> int:
    """The exploration seed of run ``index`` of ``size`` (independent of scheduling)."""
    child = (
        np.random.SeedSequence(study_seed).spawn(size)[index]
        if size <= 4096
        else np.random.SeedSequence([study_seed, index])
    )
    return int(child.generate_state(1)[0] & 0x7FFFFFFF)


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
    for source in ("model", "learned") if study.learning else ("model",):
        for form in study.forms:
            cols += [f"{source}_{form}_{m}" for m in ("state_error", "control_error", "terminal_error", "cost_gap")]
    cols += ["seconds_exact", "seconds_learning", "seconds_total"]
    return cols


def run_point(problem: dict, point: dict, *, index: int, run_seed: int, forms: tuple, learning: bool) -> dict:
    """One run of the study: the problem at ``point``, its exact optimum, the model-based and (with
    ``learning``) learned gains and composites. Typed sprl errors become the row's ``error_*``."""
    start = time.perf_counter()
    row: dict = {
        "index": index,
        "key": _key(point),
        **point,
        "run_seed": run_seed,
        "error_type": "",
        "error_message": "",
    }
    data = dict(problem)
    for name in PROBLEM_AXES:
        if name in point:
            data.pop("epsilon", None)
            data.pop("horizon", None)
            data[name] = point[name]
    learn_keys = {k: v for k, v in point.items() if k not in PROBLEM_AXES}
    if "seed" not in learn_keys:
        learn_keys["seed"] = run_seed
    data["learning"] = {**dict(problem.get("learning", {})), **learn_keys}
    try:
        pf = parse_problem(data, path="study point")
        sources = ("model", "learned") if learning else ("model",)
        run = run_problem(
            pf.problem,
            options=pf.learning,
            learning=learning,
            composites={f"{src}_{form}": (src, form) for src in sources for form in forms},
        )
        ra, rb = run.initial, run.terminal
        row["seconds_exact"] = run.seconds["exact"]
        row["model_Ka"], row["model_Kb"] = json.dumps(ra.K.tolist()), json.dumps(rb.K.tolist())
        if learning:
            row["seconds_learning"] = run.seconds["learning"]
        if run.learning_error is not None:
            exc = run.learning_error
            row["error_type"], row["error_message"] = type(exc).__name__, str(exc)[:500]
        res = run.learned
        if res is not None:
            # Each side learned is reported, also when the other failed (a partial result).
            covered = True
            for side, key, model in (("initial", "Ka", ra.K), ("terminal", "Kb", rb.K)):
                reg = getattr(res, side)
                if reg is None:
                    covered = False
                    continue
                err = float(np.abs(reg.K - model).max() / np.abs(model).max())
                est = reg.error_estimate.total
                covered = covered and err <= est
                row.update(
                    {
                        f"learned_{key}": json.dumps(reg.K.tolist()),
                        f"error_{key}": err,
                        f"estimate_{key}": est,
                        f"window_{key[-1]}": reg.window,
                    }
                )
            if res.complete:
                row["covered"] = covered
        for key, m in run.metrics.items():
            prefix = f"{key}_"
            row.update(
                {
                    prefix + "state_error": m.max_state_error,
                    prefix + "control_error": m.max_control_error,
                    prefix + "terminal_error": m.terminal_error,
                    prefix + "cost_gap": m.relative_cost_gap,
                }
            )
    except SprlError as exc:
        row["error_type"], row["error_message"] = type(exc).__name__, str(exc)[:500]
    row["seconds_total"] = time.perf_counter() - start
    return row


def _run_chunk(problem: dict, tasks: list, forms: tuple, learning: bool) -> list[dict]:
    """A chunk of runs on one worker (small tasks are chunked so that Dask's overhead stays small)."""
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        with np.errstate(all="ignore"):
            return [
                run_point(problem, point, index=i, run_seed=s, forms=forms, learning=learning) for i, point, s in tasks
            ]


def _read_rows(path: Path) -> list[dict]:
    if not path.exists():
        return []
    with path.open(newline="", encoding="utf-8") as f:
        return list(csv.DictReader(f))


def _as_float(v: Any) -> float:
    try:
        return float(v)
    except (TypeError, ValueError):
        return math.nan


def _summary(study: Study, rows: list[dict]) -> list[dict]:
    """Mean, standard deviation and count of the numeric columns per grid point, over seeds."""
    group_axes = [a for a in study.axes if a != "seed"]
    numeric = [
        c
        for c in columns(study)
        if c.startswith(("error_K", "estimate_", "seconds_"))
        or c.endswith(("state_error", "control_error", "terminal_error", "cost_gap"))
    ]
    groups: dict = {}
    for r in rows:
        groups.setdefault(tuple(str(r.get(a)) for a in group_axes), []).append(r)
    out = []
    for key, members in groups.items():
        entry = dict(zip(group_axes, key))
        entry["runs"] = len(members)
        entry["failed"] = sum(1 for r in members if r.get("error_type"))
        for c in numeric:
            vals = np.array([_as_float(r.get(c)) for r in members])
            vals = vals[np.isfinite(vals)]
            entry[f"{c}_mean"] = float(vals.mean()) if vals.size else math.nan
            entry[f"{c}_std"] = float(vals.std(ddof=1)) if vals.size > 1 else math.nan
        out.append(entry)
    return out


def _write_csv(path: Path, rows: list[dict], cols: list[str] | None = None) -> None:
    cols = cols or (list(rows[0]) if rows else [])
    tmp = path.with_name(f".{path.name}.tmp")
    with tmp.open("w", newline="", encoding="utf-8") as f:
        w = csv.DictWriter(f, fieldnames=cols, extrasaction="ignore")
        w.writeheader()
        w.writerows(rows)
    os.replace(tmp, path)


def slope_with_interval(x: np.ndarray, y: np.ndarray) -> tuple[float, float]:
    """The least-squares slope of log y on log x and the half-width of its 95 % interval."""
    lx, ly = np.log(x), np.log(y)
    if lx.size < 3 or np.ptp(lx) == 0:
        return (float(np.polyfit(lx, ly, 1)[0]) if lx.size >= 2 and np.ptp(lx) > 0 else math.nan), math.nan
    coef, cov = np.polyfit(lx, ly, 1, cov=True)
    from scipy.stats import t as student_t

    return float(coef[0]), float(student_t.ppf(0.975, lx.size - 2) * math.sqrt(cov[0, 0]))


def _plots(study: Study, rows: list[dict], out: Path) -> dict:
    files = {}
    kinds = [c for c in columns(study) if c.endswith("_state_error")]
    axis = "epsilon" if "epsilon" in study.axes else ("horizon" if "horizon" in study.axes else None)
    for name in ([axis] if axis else []) + [a for a in study.plot if a != axis]:
        fig, axes = new_figure(size=(6.4, 4.6))
        ax = axes[0][0]
        for kind in kinds:
            pts: dict = {}
            for r in rows:
                v, y = _as_float(r.get(name)), _as_float(r.get(kind))
                if name == "horizon":
                    v = 1.0 / v
                if np.isfinite(v) and np.isfinite(y) and y > 0 and v > 0:
                    pts.setdefault(v, []).append(y)
            if not pts:
                continue
            xs = np.array(sorted(pts))
            mean = np.array([np.mean(pts[x]) for x in xs])
            std = np.array([np.std(pts[x]) for x in xs])
            label = kind.removesuffix("_state_error").replace("_", " ")
            if name in PROBLEM_AXES:
                allx = np.concatenate([[x] * len(pts[x]) for x in xs])
                ally = np.concatenate([pts[x] for x in xs])
                s, ci = slope_with_interval(allx, ally)
                label += f" (slope {s:.2f} ± {ci:.2f})" if np.isfinite(ci) else f" (slope {s:.2f})"
            (line,) = ax.plot(xs, mean, "o-", label=label)
            ax.fill_between(xs, np.maximum(mean - std, mean * 1e-3), mean + std, color=line.get_color(), alpha=0.2)
        xlabel = "ε = 1/T" if name in PROBLEM_AXES else name
        ax.set_xscale("log" if name in PROBLEM_AXES or name in ("measurement_noise", "amplitude") else "linear")
        ax.set_yscale("log")
        ax.set_xlabel(xlabel)
        ax.set_ylabel("max |x(t) − x*(t)| (mean ± 1 sd over seeds)")
        ax.grid(alpha=0.3, which="both")
        if ax.lines:
            ax.legend(fontsize=8)
        fig.tight_layout()
        fname = out / f"error_vs_{'epsilon' if name in PROBLEM_AXES else name}.png"
        fig.savefig(fname, dpi=110)
        files[f"error_vs_{name}"] = str(fname)
    return files


def _chunks(tasks: list, workers: int, chunk: int | None) -> list[list]:
    size = chunk or max(1, min(64, math.ceil(len(tasks) / max(1, 4 * workers))))
    return [tasks[i : i + size] for i in range(0, len(tasks), size)]


def sweep(
    study: Study | str | Path,
    *,
    client: Any = None,
    out: str | Path | None = None,
    inline: bool = False,
    workers: int | None = None,
    chunk: int | None = None,
    progress: Callable[[str], None] | None = None,
) -> SweepResult:
    """Runs a study's grid and writes its table, summary and plots.

    Parameters
    ----------
    study : Study or path of a study file
    client : dask.distributed.Client, or a scheduler address (``"tcp://host:port"``), optional
        The cluster to run on. Default: a ``LocalCluster`` of ``workers`` single-threaded processes
        (default: the machine's cores), started and closed here.
    out : path, optional
        Folder for ``runs.csv``, ``summary.csv`` and the plots; with existing runs there, only the
        missing grid points run. Without it nothing is written.
    inline : bool
        Run in this process, without Dask.
    chunk : int, optional
        Runs per Dask task (default: the grid split into about 4 tasks per worker, at most 64 runs each).

    Returns
    -------
    SweepResult

    Examples
    --------
    Two horizons of the paper example, run in this process (no Dask):

    >>> import sprl
    >>> mass = {"horizon": 10.0, "x0": [0.5], "xT": [0.9],
    ...         "coefficients": {"A": "[[-(1 + 0.2*tau)]]", "B": [[1.0]], "Q": [[1.0]], "R": [[1.0]]}}
    >>> res = sprl.sweep(sprl.Study(mass, {"epsilon": (0.2, 0.1)}), inline=True)
    >>> [(float(r["epsilon"]), r["error_type"], r["covered"]) for r in res.rows]
    [(0.2, '', True), (0.1, '', True)]

    A cluster instead: ``sprl.sweep(study, client="tcp://scheduler:8786", out="study")``.
    """
    say = progress or (lambda s: None)
    if not isinstance(study, Study):
        study = load_study(study)
    start = time.perf_counter()
    points = grid_points(study)
    size = len(points)
    out_dir = Path(out) if out is not None else None
    runs_path = out_dir / "runs.csv" if out_dir else None
    cols = columns(study)
    done: list[dict] = []
    if runs_path is not None:
        out_dir.mkdir(parents=True, exist_ok=True)
        done = _read_rows(runs_path)
        if done and list(done[0]) != cols:
            raise InvalidArgumentError(
                f"{runs_path} holds another study's runs (its columns differ); use another --out"
            )
    have = {r["key"] for r in done}
    tasks = [
        (i, p, _run_seed(study.seed, i, size) if "seed" not in p else int(p["seed"]))
        for i, p in enumerate(points)
        if _key(p) not in have
    ]
    say(f"{size} runs in the grid, {len(done)} already in {runs_path}" if done else f"{size} runs in the grid")
    new_rows: list[dict] = []
    writer_file = None
    if runs_path is not None and tasks:
        fresh = not runs_path.exists() or runs_path.stat().st_size == 0
        writer_file = runs_path.open("a", newline="", encoding="utf-8")
        writer = csv.DictWriter(writer_file, fieldnames=cols, extrasaction="ignore")
        if fresh:
            writer.writeheader()
            writer_file.flush()

    def record(rows: list[dict]) -> None:
        new_rows.extend(rows)
        if writer_file is not None:
            writer.writerows(rows)
            writer_file.flush()
        say(f"{len(new_rows)}/{len(tasks)} runs done")

    try:
        if not tasks:
            pass
        elif inline:
            for c in _chunks(tasks, 1, chunk or 1):
                record(_run_chunk(study.problem, c, study.forms, study.learning))
        else:
            _run_dask(study, tasks, client, workers, chunk, record, say)
    finally:
        if writer_file is not None:
            writer_file.close()
    rows = sorted(done + [{k: r.get(k, "") for k in cols} for r in new_rows], key=lambda r: int(r["index"]))
    summary = _summary(study, rows)
    files = {}
    if out_dir is not None:
        _write_csv(out_dir / "summary.csv", summary)
        files = {"runs": str(runs_path), "summary": str(out_dir / "summary.csv"), **_plots(study, rows, out_dir)}
    return SweepResult(rows, summary, files, time.perf_counter() - start, len(done))


def _run_dask(study: Study, tasks: list, client: Any, workers: int | None, chunk: int | None, record, say) -> None:
    try:
        from dask.distributed import Client, LocalCluster, as_completed
    except ImportError:
        raise InvalidArgumentError(
            "sprl sweep runs on Dask: pip install 'sprl[distributed]' (or pass inline=True / "
            "--inline to run in this process)"
        ) from None
    own = None
    if client is None or isinstance(client, str):
        if client is None:
            n = workers or os.cpu_count() or 1
            cluster = LocalCluster(
                n_workers=n,
                threads_per_worker=1,
                processes=True,
                dashboard_address=":0",
                env=SINGLE_THREAD_ENV,
                silence_logs=40,
            )
            own = Client(cluster)
        else:
            own = Client(client)
        client = own
    try:
        n_workers = max(1, len(client.scheduler_info().get("workers", {})) or (workers or 1))
        dash = getattr(client, "dashboard_link", None)
        say(f"Dask: {n_workers} workers" + (f", dashboard {dash}" if dash else ""))
        # The problem is a small dict: sent with each task (a scattered copy would be shared by key
        # between studies on one client, and could be released under another's feet).
        futures = [
            client.submit(_run_chunk, study.problem, c, study.forms, study.learning, pure=False, retries=1)
            for c in _chunks(tasks, n_workers, chunk)
        ]
        for fut in as_completed(futures):
            record(fut.result())
    finally:
        if own is not None:
            cluster = getattr(own, "cluster", None)
            own.close()
            if cluster is not None:
                cluster.close()
