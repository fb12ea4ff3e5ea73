"""Studies on Dask: a real LocalCluster, an external scheduler and worker,
resumption after a killed run, failing grid points, and determinism across
worker counts."""

import csv
import json
import subprocess
import sys
import time
from pathlib import Path

import pytest

import sprl
from sprl.sweep import columns, parse_study

pytest.importorskip("distributed")

ROOT = Path(__file__).resolve().parents[1]
PROBLEM = (ROOT / "examples" / "paper.toml").read_text()


def study_file(tmp_path, axes: str, outputs: str = "") -> Path:
    (tmp_path / "paper.toml").write_text(PROBLEM)
    f = tmp_path / "study.toml"
    f.write_text(f'problem = "paper.toml"\n[axes]\n{axes}\n' + (f"[outputs]\n{outputs}\n" if outputs else ""))
    return f


def read(path) -> list[dict]:
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


def results(rows):
    """The rows without their timings, keyed by grid point."""
    return {r["key"]: {k: v for k, v in r.items() if not k.startswith("seconds")} for r in rows}


def test_results_do_not_depend_on_the_workers(tmp_path):
    f = study_file(tmp_path, "epsilon = [0.5, 0.2]\nwindow = [1.0, 2.0]", 'forms = ["feedback"]')
    inline = sprl.sweep(f, inline=True)
    one = sprl.sweep(f, workers=1, out=tmp_path / "one")
    two = sprl.sweep(f, workers=2, out=tmp_path / "two")
    assert len(inline.rows) == 4 and not any(r["error_type"] for r in inline.rows)
    assert results(read(tmp_path / "one" / "runs.csv")) == results(read(tmp_path / "two" / "runs.csv"))
    # The seeds come from SeedSequence.spawn by grid index: distinct, and the same in every engine.
    seeds = [r["run_seed"] for r in two.rows]
    assert len(set(seeds)) == 4 and seeds == [r["run_seed"] for r in one.rows]
    assert [float(r["error_Ka"]) for r in two.rows] == pytest.approx([r["error_Ka"] for r in inline.rows], rel=1e-12)


def test_an_external_scheduler_and_worker(tmp_path):
    f = study_file(tmp_path, "epsilon = [0.5, 0.2]\nseed = [0, 1]", 'forms = ["feedback"]\nlearning = false')
    sched_file = tmp_path / "scheduler.json"
    sched = subprocess.Popen(
        ["dask", "scheduler", "--scheduler-file", str(sched_file), "--port", "0", "--no-dashboard"],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    worker = None
    try:
        for _ in range(200):
            if sched_file.exists() and sched_file.stat().st_size:
                break
            time.sleep(0.1)
        address = json.loads(sched_file.read_text())["address"]
        worker = subprocess.Popen(
            ["dask", "worker", address, "--nthreads", "1", "--no-dashboard"],
            stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL,
        )
        out = tmp_path / "out"
        proc = subprocess.run(
            [sys.executable, "-m", "sprl", "sweep", str(f), "--out", str(out), "--scheduler", address],
            capture_output=True,
            text=True,
            timeout=120,
        )
        assert proc.returncode == 0, proc.stderr
        rows = read(out / "runs.csv")
        assert len(rows) == 4 and all(float(r["model_feedback_state_error"]) > 0 for r in rows)
    finally:
        for p in (worker, sched):
            if p is not None:
                p.terminate()
                p.wait(timeout=30)


def test_a_killed_study_resumes_without_repeating_runs(tmp_path):
    f = study_file(
        tmp_path, "epsilon = {start = 0.5, stop = 0.05, num = 12, scale = 'log'}\nseed = [0, 1]", 'forms = ["feedback"]'
    )
    out = tmp_path / "out"
    proc = subprocess.Popen(
        [sys.executable, "-m", "sprl", "sweep", str(f), "--out", str(out), "--inline", "--quiet"],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    runs = out / "runs.csv"
    deadline = time.time() + 120
    while time.time() < deadline and not (runs.exists() and len(runs.read_text().splitlines()) >= 4):
        time.sleep(0.05)
    proc.kill()
    proc.wait()
    partial = read(runs)
    assert 3 <= len(partial) < 24
    res = sprl.sweep(f, out=out, inline=True)
    assert res.skipped == len(partial)
    final = read(runs)
    assert len(final) == 24 and len({r["key"] for r in final}) == 24  # nothing twice, nothing lost
    again = sprl.sweep(f, out=out, inline=True)
    assert again.skipped == 24 and len(read(runs)) == 24


def test_a_failing_grid_point_is_a_row_not_a_lost_task(tmp_path):
    # window = 1000 is longer than the horizon: learning refuses it with a typed error.
    f = study_file(tmp_path, "window = [2.0, 1000.0]", 'forms = ["feedback"]')
    res = sprl.sweep(f, workers=1, out=tmp_path / "out")
    by_window = {float(r["window"]): r for r in res.rows}
    assert by_window[2.0]["error_type"] == ""
    assert by_window[1000.0]["error_type"] == "InvalidArgumentError" and "window" in by_window[1000.0]["error_message"]
    summary = {float(r["window"]): r for r in read(tmp_path / "out" / "summary.csv")}
    assert int(summary[1000.0]["failed"]) == 1 and (tmp_path / "out" / "error_vs_epsilon.png").exists() is False


def test_the_cli_writes_the_table_summary_and_plot(tmp_path):
    f = study_file(tmp_path, "epsilon = [0.5, 0.2, 0.1]\nseed = [0, 1]", 'forms = ["feedback"]')
    out = tmp_path / "out"
    proc = subprocess.run(
        [sys.executable, "-m", "sprl", "sweep", str(f), "--out", str(out), "--workers", "2"],
        capture_output=True,
        text=True,
        timeout=180,
    )
    assert proc.returncode == 0, proc.stderr
    assert "dashboard" in proc.stderr and "6/6 runs done" in proc.stderr
    rows = read(out / "runs.csv")
    assert list(rows[0]) == columns(sprl.load_study(f))
    summary = read(out / "summary.csv")
    assert len(summary) == 3 and all(int(r["runs"]) == 2 for r in summary)
    assert (out / "error_vs_epsilon.png").stat().st_size > 10_000


@pytest.mark.parametrize(
    "text, words",
    [
        ('problem = "paper.toml"\n', "[axes]"),
        ('problem = "paper.toml"\n[axes]\nbogus = [1]\n', "'bogus' is not an axis"),
        ('problem = "paper.toml"\n[axes]\nepsilon = []\n', "empty"),
        ('problem = "paper.toml"\n[axes]\nepsilon = [0.1]\nhorizon = [10.0]\n', "not both"),
        ('problem = "missing.toml"\n[axes]\nepsilon = [0.1]\n', "cannot read"),
        ('problem = "paper.toml"\n[axes]\nepsilon = [0.1]\n[outputs]\nforms = ["sideways"]\n', "forms"),
        ('problem = "paper.toml"\n[axes]\nseed = {start = 0, stop = 1e9}\n', "integer range"),
    ],
)
def test_bad_studies_are_refused_by_key(tmp_path, text, words):
    (tmp_path / "paper.toml").write_text(PROBLEM)
    f = tmp_path / "study.toml"
    f.write_text(text)
    with pytest.raises(sprl.SprlError, match=words.replace("[", r"\[").replace("]", r"\]")):
        sprl.load_study(f)


def test_unreadable_study_files_are_problem_file_errors(tmp_path):
    # a study file is read like a problem file (read_toml): a non-UTF-8 one raised a raw UnicodeDecodeError
    f = tmp_path / "study.toml"
    f.write_bytes(b"\xff\xfe[axes]\n")
    with pytest.raises(sprl.ProblemFileError, match="not valid TOML"):
        sprl.load_study(f)
    with pytest.raises(sprl.ProblemFileError, match="directory"):
        sprl.load_study(tmp_path)
    (tmp_path / "bad.toml").write_bytes(b"\xff")
    f.write_text('problem = "bad.toml"\n[axes]\nepsilon = [0.1]\n')
    with pytest.raises(sprl.ProblemFileError, match="study: .*not valid TOML"):
        sprl.load_study(f)


def test_parse_study_inline_problem():
    from sprl.problem_file import tomllib  # tomli on 3.10

    data = tomllib.loads(PROBLEM)
    study = parse_study({"problem": data, "axes": {"seed": {"start": 0, "stop": 3}}})
    assert study.axes == {"seed": (0, 1, 2)} and study.size == 3


def test_ctrl_c_to_the_process_group_stops_the_study_quietly(tmp_path):
    # A terminal's Ctrl-C signals every process of the group: each Dask worker printed a
    # KeyboardInterrupt traceback (30+ lines); now only this process handles it.
    import os
    import signal

    f = study_file(
        tmp_path,
        "epsilon = {start = 0.5, stop = 0.01, num = 40, scale = 'log'}\nseed = {start = 0, stop = 20}",
        'forms = ["feedback"]',
    )
    out = tmp_path / "out"
    proc = subprocess.Popen(
        [sys.executable, "-m", "sprl", "sweep", str(f), "--out", str(out), "--workers", "2"],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        text=True,
        start_new_session=True,
    )
    seen, deadline = "", time.time() + 120
    while "runs done" not in seen and time.time() < deadline:
        seen += proc.stderr.readline()
    os.killpg(proc.pid, signal.SIGINT)
    err = seen + proc.communicate(timeout=60)[1]
    assert proc.returncode == 130, err[-800:]
    assert "Traceback" not in err and err.strip().endswith("sprl: interrupted"), err[-800:]
    # What was written is whole: every row has its key and every key is a grid point's, once.
    rows = read(out / "runs.csv")
    assert 0 < len(rows) < 800 and len({r["key"] for r in rows}) == len(rows)
