"""A study's ledger (runs.csv): torn rows from a kill or a full disk, typed resumption, a changed
study, concurrent writers, a tampered file, and the sweep's own arguments."""

import errno
import fcntl
import os
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

import sprl
from sprl.sweep import ledger as ledger_module

ROOT = Path(__file__).resolve().parents[1]
PROBLEM = (ROOT / "examples" / "paper.toml").read_text()


def study_file(tmp_path, axes="epsilon = [0.2, 0.1]\nseed = [0, 1]", seed=None) -> Path:
    (tmp_path / "paper.toml").write_text(PROBLEM)
    f = tmp_path / "study.toml"
    head = f"seed = {seed}\n" if seed is not None else ""
    f.write_text(f'{head}problem = "paper.toml"\n[axes]\n{axes}\n[outputs]\nforms = ["feedback"]\n')
    return f


def without_timings(rows):
    return {r["key"]: {k: v for k, v in r.items() if not k.startswith("seconds")} for r in rows}


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    """The study run once, start to end, into a fresh folder."""
    tmp = tmp_path_factory.mktemp("reference")
    res = sprl.sweep(study_file(tmp), out=tmp / "out", inline=True)
    return without_timings(res.rows), (tmp / "out" / "runs.csv").read_bytes(), (tmp / "out" / "study.json").read_bytes()


def test_a_torn_last_row_is_dropped_and_its_run_done_again(tmp_path, reference):
    rows, data, identity = reference
    f, out = study_file(tmp_path), tmp_path / "out"
    out.mkdir()
    (out / "study.json").write_bytes(identity)
    (out / "runs.csv").write_bytes(data[: len(data) - 40])  # the last row cut 40 bytes short
    res = sprl.sweep(f, out=out, inline=True)
    assert res.skipped == 3
    # Every run exactly once, with the values of the uninterrupted study.
    assert (out / "runs.csv").read_bytes().count(b"\n") == 5
    assert without_timings(res.rows) == rows


def test_resumed_rows_keep_their_types(tmp_path, reference):
    f, out = study_file(tmp_path), tmp_path / "out"
    first = sprl.sweep(f, out=out, inline=True)
    again = sprl.sweep(f, out=out, inline=True)
    assert again.skipped == 4
    assert without_timings(again.rows) == without_timings(first.rows) == reference[0]
    row = again.rows[0]
    assert row["covered"] is True and isinstance(row["error_Ka"], float) and isinstance(row["seed"], int)


def test_a_full_disk_mid_row_loses_no_run(tmp_path, monkeypatch, reference):
    f, out = study_file(tmp_path), tmp_path / "out"
    real_write, calls = os.write, []

    def full_disk(fd, data):
        calls.append(len(data))
        if len(calls) == 3:  # the header, one row, then half a row and ENOSPC
            real_write(fd, data[: len(data) // 2])
            raise OSError(errno.ENOSPC, "No space left on device")
        return real_write(fd, data)

    monkeypatch.setattr(ledger_module.os, "write", full_disk)
    with pytest.raises(OSError, match="space"):
        sprl.sweep(f, out=out, inline=True)
    monkeypatch.setattr(ledger_module.os, "write", real_write)
    res = sprl.sweep(f, out=out, inline=True)
    assert res.skipped == 1
    assert without_timings(res.rows) == reference[0]
    assert (out / "runs.csv").read_bytes().count(b"\n") == 5


@pytest.mark.skipif(not hasattr(os, "fork"), reason="needs RLIMIT_FSIZE (POSIX)")
def test_a_file_size_limit_mid_row_loses_no_run(tmp_path, reference):
    # The kernel, not a stub, refuses the write: RLIMIT_FSIZE stops runs.csv half-way through its third line,
    # as a full disk would (a short write, then EFBIG), in a child process of its own.
    rows, data, _ = reference
    lines = data.splitlines(keepends=True)
    limit = len(lines[0]) + len(lines[1]) + len(lines[2]) // 2
    f, out = study_file(tmp_path), tmp_path / "out"
    child = (
        "import resource, signal, sys, sprl\n"
        "signal.signal(signal.SIGXFSZ, signal.SIG_IGN)\n"
        f"resource.setrlimit(resource.RLIMIT_FSIZE, ({limit}, {limit}))\n"
        f"sprl.sweep({str(f)!r}, out={str(out)!r}, inline=True)\n"
    )
    run = subprocess.run([sys.executable, "-c", child], capture_output=True, text=True, timeout=300)
    assert run.returncode != 0 and ("short write" in run.stderr or "File too large" in run.stderr), run.stderr
    assert len((out / "runs.csv").read_bytes()) == limit  # the torn row is on disk
    res = sprl.sweep(f, out=out, inline=True)
    assert res.skipped == 1
    assert without_timings(res.rows) == rows
    assert (out / "runs.csv").read_bytes().count(b"\n") == 5


def test_a_changed_study_is_refused_in_the_same_folder(tmp_path):
    f, out = study_file(tmp_path, axes="epsilon = [0.2]"), tmp_path / "out"
    sprl.sweep(f, out=out, inline=True)
    study_file(tmp_path, axes="epsilon = [0.2]", seed=7)  # the study seed changes every run's seed
    with pytest.raises(sprl.InvalidArgumentError, match="another study"):
        sprl.sweep(f, out=out, inline=True)
    study_file(tmp_path, axes="epsilon = [0.2]")
    (tmp_path / "paper.toml").write_text(PROBLEM.replace("0.9", "0.8"))  # the base problem's xT
    with pytest.raises(sprl.InvalidArgumentError, match="another study"):
        sprl.sweep(f, out=out, inline=True)
    (tmp_path / "paper.toml").write_text(PROBLEM)  # the same study again: it resumes
    assert sprl.sweep(f, out=out, inline=True).skipped == 1
    (out / "study.json").unlink()  # runs whose study cannot be told (an earlier sprl's folder)
    with pytest.raises(sprl.InvalidArgumentError, match="no study.json"):
        sprl.sweep(f, out=out, inline=True)


def test_a_second_writer_is_locked_out(tmp_path):
    f, out = study_file(tmp_path, axes="epsilon = [0.2]"), tmp_path / "out"
    out.mkdir()
    with (out / ".lock").open("a") as held:
        fcntl.flock(held.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)
        with pytest.raises(sprl.InvalidArgumentError, match="another sweep is writing"):
            sprl.sweep(f, out=out, inline=True)
    assert sprl.sweep(f, out=out, inline=True).rows  # released: it runs


def test_a_tampered_row_is_refused_with_its_line(tmp_path):
    f, out = study_file(tmp_path, axes="epsilon = [0.2, 0.1]"), tmp_path / "out"
    sprl.sweep(f, out=out, inline=True)
    runs = out / "runs.csv"
    lines = runs.read_text().splitlines(keepends=True)
    lines[1] = "x" + lines[1]  # the index of the first run is no longer an integer
    runs.write_text("".join(lines))
    with pytest.raises(sprl.InvalidArgumentError, match="line 2"):
        sprl.sweep(f, out=out, inline=True)


@pytest.mark.parametrize("kw", [{"workers": -1}, {"workers": 0}, {"chunk": -1}, {"chunk": 0}, {"workers": True}])
def test_workers_and_chunk_are_checked(tmp_path, kw):
    with pytest.raises(sprl.InvalidArgumentError, match=next(iter(kw))):
        sprl.sweep(study_file(tmp_path, axes="epsilon = [0.2]"), **kw)


@pytest.mark.parametrize(
    "outputs, word",
    [("forms = 3", "forms"), ('plot = [["a"]]', "plot"), ('forms = ["feedback"]\nplot = ["nope"]', "plot")],
)
def test_bad_outputs_are_typed_errors(tmp_path, outputs, word):
    f = study_file(tmp_path, axes="epsilon = [0.2]")
    f.write_text(f'problem = "paper.toml"\n[axes]\nepsilon = [0.2]\n[outputs]\n{outputs}\n')
    with pytest.raises(sprl.SprlError, match=word):
        sprl.sweep(f, inline=True)


def test_a_grid_too_large_is_refused_before_it_is_expanded(tmp_path):
    axes = "epsilon = {start = 0.5, stop = 0.01, num = 100000}\nwindow = {start = 1.0, stop = 9.0, num = 100000}"
    start = time.perf_counter()
    with pytest.raises(sprl.InvalidArgumentError, match="1e\\+10 runs"):
        sprl.sweep(study_file(tmp_path, axes=axes), inline=True)
    assert time.perf_counter() - start < 5.0  # refused from the axes' lengths, not a 1e10-point grid


def test_a_scheduler_that_never_answers_is_refused(tmp_path):
    pytest.importorskip("distributed")
    server = socket.socket()
    server.bind(("127.0.0.1", 0))
    server.listen(4)
    held = []
    threading.Thread(target=lambda: held.append(server.accept()), daemon=True).start()
    address = f"tcp://127.0.0.1:{server.getsockname()[1]}"
    start = time.perf_counter()
    with pytest.raises(sprl.InvalidArgumentError, match="no Dask scheduler answered"):
        sprl.sweep(study_file(tmp_path, axes="epsilon = [0.2]"), client=address)
    # SCHEDULER_TIMEOUT (10 s) and the thread's 2 s grace, not forever.
    assert time.perf_counter() - start < 30.0
    server.close()


def test_the_band_label_names_what_varies():
    from sprl.sweep.figures import spread_label

    mass = {"horizon": 10.0, "x0": [0.5], "xT": [0.9], "coefficients": {"A": [[-1.0]], "B": [[1.0]]}}
    seeds = sprl.Study(mass, {"epsilon": (0.2, 0.1), "seed": (0, 1, 2)})
    assert spread_label(seeds, "epsilon") == "mean ± 1 sd over seeds"
    # Against a learning option with epsilon varying too, the band is epsilon's effect as well as the seeds'.
    both = sprl.Study(mass, {"epsilon": (0.2, 0.1), "window": (1.0, 2.0), "seed": (0, 1)})
    assert spread_label(both, "window") == "mean ± 1 sd over epsilon, seeds"
    assert spread_label(sprl.Study(mass, {"epsilon": (0.2, 0.1)}), "epsilon") == "one run per point"


@pytest.mark.parametrize(
    "axes, word",
    [
        ("epsilon = [1979-05-27]", "epsilon"),
        ('seed = ["a"]', "seed"),
        ("epsilon = [0.0]", "epsilon"),
        ("window = [1979-05-27]", "window"),
    ],
)
def test_bad_axis_values_are_typed_errors(tmp_path, axes, word):
    with pytest.raises(sprl.InvalidArgumentError, match=f"\\[axes\\] {word}: each value must be"):
        sprl.sweep(study_file(tmp_path, axes=axes), inline=True)


def test_a_table_of_other_columns_is_refused_untouched(tmp_path):
    f, out = study_file(tmp_path, axes="epsilon = [0.2]"), tmp_path / "out"
    sprl.sweep(f, out=out, inline=True)
    runs = out / "runs.csv"
    lines = runs.read_text().splitlines(keepends=True)
    lines[0] = lines[0].rstrip("\n") + ",extra\n"  # as an sprl with another column would have written it
    runs.write_text("".join(lines))
    before = runs.read_bytes()
    with pytest.raises(sprl.InvalidArgumentError, match="columns differ"):
        sprl.sweep(f, out=out, inline=True)
    assert runs.read_bytes() == before  # no row "repaired" away
