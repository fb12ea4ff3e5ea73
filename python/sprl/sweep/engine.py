"""The study engine: runs the grid on Dask (or in this process), resumes, writes the table and figures."""

from __future__ import annotations

import contextlib
import math
import os
import signal
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from ..errors import InvalidArgumentError
from .figures import draw_figures
from .ledger import Ledger, one_line
from .run import run_chunk
from .study import Study, columns, grid_points, load_study, point_key, seed_of_run
from .table import summarize, write_csv

#: Environment of the workers: one BLAS and faer thread each, so workers do not oversubscribe cores.
SINGLE_THREAD_ENV = {
    "OPENBLAS_NUM_THREADS": "1",
    "OMP_NUM_THREADS": "1",
    "MKL_NUM_THREADS": "1",
    "RAYON_NUM_THREADS": "1",
}

#: Seconds to wait for a scheduler given by address before refusing it.
SCHEDULER_TIMEOUT = 10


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
    for name, value in (("workers", workers), ("chunk", chunk)):
        if value is not None and (isinstance(value, bool) or not isinstance(value, int) or value < 1):
            raise InvalidArgumentError(f"{name} must be an integer >= 1, got {value!r}")
    if not isinstance(study, Study):
        study = load_study(study)
    start = time.perf_counter()
    points = grid_points(study)
    size = len(points)
    cols = columns(study)
    ledger = Ledger(Path(out), study, cols) if out is not None else None
    done = ledger.open() if ledger is not None else []
    have = {r["key"] for r in done}
    tasks = [
        (i, p, seed_of_run(study.seed, i, size) if "seed" not in p else int(p["seed"]))
        for i, p in enumerate(points)
        if point_key(p) not in have
    ]
    runs_path = ledger.path if ledger is not None else None
    say(f"{size} runs in the grid, {len(done)} already in {runs_path}" if done else f"{size} runs in the grid")
    new_rows: list[dict] = []

    def record(rows: list[dict]) -> None:
        rows = [one_line(r) for r in rows]
        new_rows.extend(rows)
        if ledger is not None:
            ledger.append(rows)
        say(f"{len(new_rows)}/{len(tasks)} runs done")

    try:
        if not tasks:
            pass
        elif inline:
            for c in _chunks(tasks, 1, chunk or 1):
                record(run_chunk(study.problem, c, study))
        else:
            _run_dask(study, tasks, client, workers, chunk, record, say)
    finally:
        if ledger is not None:
            ledger.close()
    out_dir = Path(out) if out is not None else None
    rows = sorted(done + [{k: r.get(k, "") for k in cols} for r in new_rows], key=lambda r: int(r["index"]))
    summary = summarize(study, rows)
    files = {}
    if out_dir is not None:
        write_csv(out_dir / "summary.csv", summary)
        files = {"runs": str(runs_path), "summary": str(out_dir / "summary.csv"), **draw_figures(study, rows, out_dir)}
    return SweepResult(rows, summary, files, time.perf_counter() - start, len(done))


def local_cluster(workers: int) -> Any:
    """The default cluster: a ``LocalCluster`` of ``workers`` single-threaded worker processes that leave
    Ctrl-C to this process."""
    from dask.distributed import LocalCluster

    with _workers_ignore_ctrl_c():
        return LocalCluster(
            n_workers=workers,
            threads_per_worker=1,
            processes=True,
            dashboard_address=":0",
            env=SINGLE_THREAD_ENV,
            # Errors too: a worker whose scheduler closes under it (Ctrl-C, a loaded machine) logs its failed
            # heartbeat with a traceback; a task's own failure is a row of the table, a lost worker the
            # client's error.
            silence_logs=50,
        )


@contextlib.contextmanager
def _workers_ignore_ctrl_c():
    """Ctrl-C in a terminal signals the whole process group: the local workers, started with SIGINT
    ignored (a disposition a spawned process inherits), leave it to this process, which stops the study
    and closes the cluster; otherwise each printed a KeyboardInterrupt traceback."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    previous = signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, previous)


def _connect(Client: Any, address: str) -> Any:
    """A client of the scheduler at ``address``, or a typed error within SCHEDULER_TIMEOUT: Dask's own
    timeout does not cover a peer that accepts the connection and never answers, so the client is
    made on a daemon thread that is abandoned if it does not return in time."""
    box: dict = {}

    def make() -> None:
        try:
            box["client"] = Client(address, timeout=SCHEDULER_TIMEOUT)
        except BaseException as exc:  # noqa: BLE001 -- reported below, typed
            box["error"] = exc

    worker = threading.Thread(target=make, name="sprl-dask-connect", daemon=True)
    worker.start()
    worker.join(SCHEDULER_TIMEOUT + 2)
    if "client" in box:
        return box["client"]
    exc = box.get("error")
    why = f"{type(exc).__name__}: {str(exc)[:200]}" if exc is not None else "no answer"
    raise InvalidArgumentError(
        f"no Dask scheduler answered at {address!r} within {SCHEDULER_TIMEOUT} s ({why}); check the address "
        "(tcp://host:port of a running dask scheduler)"
    )


def _run_dask(study: Study, tasks: list, client: Any, workers: int | None, chunk: int | None, record, say) -> None:
    try:
        from dask.distributed import Client, as_completed
    except ImportError:
        raise InvalidArgumentError(
            "sprl sweep runs on Dask: pip install 'sprl[distributed]' (or pass inline=True / "
            "--inline to run in this process)"
        ) from None
    own = None
    if client is None or isinstance(client, str):
        if client is None:
            own = Client(local_cluster(workers or os.cpu_count() or 1))
        else:
            own = _connect(Client, client)
        client = own
    try:
        n_workers = max(1, len(client.scheduler_info().get("workers", {})) or (workers or 1))
        dash = getattr(client, "dashboard_link", None)
        say(f"Dask: {n_workers} workers" + (f", dashboard {dash}" if dash else ""))
        # The problem is a small dict: sent with each task (a scattered copy would be shared by key
        # between studies on one client, and could be released under another's feet).
        futures = [
            client.submit(run_chunk, study.problem, c, study, pure=False, retries=1)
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
