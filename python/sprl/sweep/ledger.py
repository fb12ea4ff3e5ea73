"""A study's ledger, ``runs.csv``: one writer at a time, one row per write, torn rows dropped on resume,
values read back with their types, and runs of another study refused.

A kill or a full disk can cut the last row short. Each row is one line (messages have their line breaks
replaced) written by a single ``write`` to a file opened for appending, so only the last line can be
torn; on resume a last line without its newline, or with the wrong number of fields, is cut off the
file and its run is done again. The study's identity (its base problem, axes, forms, learning and seed,
which fix every run's problem and seed) is kept in ``study.json`` beside it.
"""

from __future__ import annotations

import contextlib
import csv
import hashlib
import io
import json
import os
from pathlib import Path
from typing import Any

from ..errors import InvalidArgumentError
from .study import REFUSED, Study

try:  # POSIX; elsewhere concurrent writers are not locked out
    import fcntl
except ImportError:  # pragma: no cover
    fcntl = None  # type: ignore[assignment]

#: Columns kept as text; ``covered`` is a bool, ``index`` and ``run_seed`` integers, the axes come
#: back from ``key`` and every other column is a number (or empty).
_TEXT = ("key", "error_type", "error_message")
_TEXT_PREFIXES = ("model_K", "learned_K")


def fingerprint(study: Study) -> str:
    """A hash of what fixes every run: the base problem, the axes, the forms, learning, the seed and the orders."""
    ident = {
        "problem": study.problem,
        "axes": {k: list(v) for k, v in study.axes.items()},
        "forms": list(study.forms),
        "learning": study.learning,
        "seed": study.seed,
    }
    if study.orders != (1,):
        ident["orders"] = list(study.orders)  # only when asked: first-order studies keep their identity
    return hashlib.sha256(json.dumps(ident, sort_keys=True, default=str).encode()).hexdigest()


def one_line(row: dict) -> dict:
    """The row with its text's line breaks replaced by spaces (a row is one line of the file)."""
    return {k: (" ".join(v.splitlines()) if isinstance(v, str) else v) for k, v in row.items()}


class Ledger:
    """``runs.csv`` in ``out`` for ``study``: opened (locked, checked, repaired) by :meth:`open`."""

    def __init__(self, out: Path, study: Study, cols: list[str]):
        self.out, self.study, self.cols = out, study, cols
        self.path = out / "runs.csv"
        self._fd: int | None = None
        self._lock: Any = None

    def open(self) -> list[dict]:
        """Locks the folder against other writers, checks the study's identity, drops a torn last row
        and returns the runs already done, typed."""
        self.out.mkdir(parents=True, exist_ok=True)
        self._lock = (self.out / ".lock").open("a")
        if fcntl is not None:
            try:
                fcntl.flock(self._lock.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)
            except OSError:
                self.close()
                raise InvalidArgumentError(
                    f"another sweep is writing to {self.out}; wait for it to finish, or use another --out"
                ) from None
        try:
            self._check_identity()
            done = self._read()
        except BaseException:
            self.close()
            raise
        return done

    def _check_identity(self) -> None:
        ident_path = self.out / "study.json"
        mine = fingerprint(self.study)
        has_runs = self.path.exists() and self.path.stat().st_size > 0
        if ident_path.exists():
            try:
                theirs = json.loads(ident_path.read_text(encoding="utf-8")).get("fingerprint")
            except (OSError, ValueError, AttributeError):
                theirs = None
        else:
            theirs = None
        if has_runs and theirs is None:
            raise InvalidArgumentError(
                f"{self.out} holds runs but no study.json naming their study (written by an earlier sprl, or "
                "not by sprl), so they cannot be checked against this study; use another --out, or delete the "
                "folder to start over"
            )
        if has_runs and theirs != mine:
            raise InvalidArgumentError(
                f"{self.out} holds the runs of another study (its base problem, axes, forms, learning, seed or orders "
                "differ, which change every run's problem or seed); use another --out, or delete the folder "
                "to start over"
            )
        if theirs != mine:
            tmp = ident_path.with_name(".study.json.tmp")
            tmp.write_text(json.dumps({"fingerprint": mine}) + "\n", encoding="utf-8")
            os.replace(tmp, ident_path)

    def _read(self) -> list[dict]:
        if not self.path.exists():
            return []
        data = self.path.read_bytes()
        lines = data.split(b"\n")
        complete, torn = lines[:-1], lines[-1]
        # The header first, before any repair: a file of other columns is refused untouched.
        if complete and next(csv.reader([complete[0].decode("utf-8", "replace")]), []) != self.cols:
            raise InvalidArgumentError(
                f"{self.path} holds another study's runs (its columns differ); use another --out"
            )
        # A last line without its newline, or with the wrong field count, was cut short by a kill or a full
        # disk: drop it (its run is done again).
        if len(complete) > 1 and self._fields(complete[-1]) != len(self.cols):
            torn = complete.pop() + b"\n" + torn
        if torn:
            with self.path.open("r+b") as f:
                f.truncate(sum(len(line) + 1 for line in complete))
        if not complete:
            return []
        rows = []
        for number, line in enumerate(complete[1:], start=2):
            values = next(csv.reader([line.decode("utf-8", "replace")]), [])
            if len(values) != len(self.cols):
                raise InvalidArgumentError(
                    f"{self.path}, line {number}: {len(values)} fields for {len(self.cols)} columns (the file was "
                    "edited or damaged); delete the line or the folder to run it again"
                )
            rows.append(self._typed(dict(zip(self.cols, values)), number))
        return rows

    @staticmethod
    def _fields(line: bytes) -> int:
        return len(next(csv.reader([line.decode("utf-8", "replace")]), []))

    def _typed(self, row: dict, number: int) -> dict:
        try:
            axes = json.loads(row["key"])
            out: dict = {}
            for col, v in row.items():
                if col in axes:
                    out[col] = axes[col]
                elif col in ("index", "run_seed"):
                    out[col] = int(v)
                elif col in _TEXT or col.startswith(_TEXT_PREFIXES) or col.endswith(REFUSED) or v == "":
                    out[col] = v
                elif col == "covered":
                    out[col] = {"True": True, "False": False}[v]
                else:
                    out[col] = float(v)
            if set(axes) != set(self.study.axes):
                raise KeyError("axes")
        except (ValueError, KeyError, TypeError, AttributeError):
            raise InvalidArgumentError(
                f"{self.path}, line {number}: a value does not read back as its column's type (the file was edited "
                "or damaged); delete the line or the folder to run it again"
            ) from None
        return out

    def append(self, rows: list[dict]) -> None:
        """Appends rows, each by one write of one line."""
        if self._fd is None:
            fresh = not self.path.exists() or self.path.stat().st_size == 0
            self._fd = os.open(self.path, os.O_WRONLY | os.O_APPEND | os.O_CREAT, 0o666)
            if fresh:
                self._write(dict(zip(self.cols, self.cols)))
        for row in rows:
            self._write(row)

    def _write(self, row: dict) -> None:
        buf = io.StringIO()
        csv.DictWriter(buf, fieldnames=self.cols, extrasaction="ignore", lineterminator="\n").writerow(one_line(row))
        data = buf.getvalue().encode("utf-8")
        written = os.write(self._fd, data)
        if written != len(data):
            raise OSError(f"{self.path}: short write ({written} of {len(data)} bytes; is the disk full?)")

    def close(self) -> None:
        if self._fd is not None:
            os.close(self._fd)
            self._fd = None
        if self._lock is not None:
            with contextlib.suppress(OSError):
                self._lock.close()
            self._lock = None
