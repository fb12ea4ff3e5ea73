"""The study engine: runs the grid on Dask (or in this process), resumes, writes the table and figures."""

from __future__ import annotations

import csv
import math
import os
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from ..errors import InvalidArgumentError
from .figures import draw_figures
from .run import run_chunk
from .study import Study, columns, grid_points, load_study, point_key, seed_of_run
from .table import read_rows, summarize, write_csv

#: Environment of the workers: one BLAS and faer thread each, so workers do not oversubscribe cores.
SINGLE_THREAD_ENV = {
    "OPENBLAS_NUM_THREADS": "1",
    "OMP_NUM_THREADS": "1",
    "MKL_NUM_THREADS": "1",
    "RAYON_NUM_THREADS": "1",
}


@dataclass(frozen=True)
class SweepResult:
    """What a study produced: every row (including those resumed from ``out``), the summary rows,
    the files written and the wall time."""

    rows: list
    summary: list
    files: dict = field(default_factory=dict)
    seconds: float = 0.0
    skipped: int = 0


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
        done = read_rows(runs_path)
        if done and list(done[0]) != cols:
            raise InvalidArgumentError(
                f"{runs_path} holds another study's runs (its columns differ); use another --out"
            )
    have = {r["key"] for r in done}
    tasks = [
        (i, p, seed_of_run(study.seed, i, size) if "seed" not in p else int(p["seed"]))
        for i, p in enumerate(points)
        if point_key(p) not in have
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
                record(run_chunk(study.problem, c, study.forms, study.learning))
        else:
            _run_dask(study, tasks, client, workers, chunk, record, say)
    finally:
        if writer_file is not None:
            writer_file.close()
    rows = sorted(done + [{k: r.get(k, "") for k in cols} for r in new_rows], key=lambda r: int(r["index"]))
    summary = summarize(study, rows)
    files = {}
    if out_dir is not None:
        write_csv(out_dir / "summary.csv", summary)
        files = {"runs": str(runs_path), "summary": str(out_dir / "summary.csv"), **draw_figures(study, rows, out_dir)}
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
            client.submit(run_chunk, study.problem, c, study.forms, study.learning, pure=False, retries=1)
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
