import json
import re
import subprocess
import sys
from pathlib import Path

import pytest

from sprl.cli import main

PAPER = """
epsilon = 0.1
x0 = [0.5]
xT = [0.9]
[coefficients]
A = "[[-(1 + 0.2*tau)]]"
B = [[1.0]]
Q = [[1.0]]
R = [[1.0]]
[learning]
window = 2.0
"""


def test_solve_writes_every_json_key(tmp_path, capsys):
    f = tmp_path / "paper.toml"
    f.write_text(PAPER)
    out = tmp_path / "out.json"
    png = tmp_path / "out.png"
    assert main(["solve", str(f), "--json", str(out), "--plot", str(png), "--points", "51", "--quiet"]) == 0
    d = json.loads(out.read_text())
    for key in ("epsilon", "horizon", "states", "inputs", "model", "learned", "optimal", "composite", "warnings"):
        assert key in d
    assert d["warnings"] == []
    assert set(d["model"]) == {"Ka", "Kb", "Pa", "Pb"}
    for key in (
        "Ka",
        "Kb",
        "Pa",
        "Pb",
        "iterations",
        "rank",
        "initial_gain_source",
        "error_estimate",
        "drift",
        "pair_error",
        "window",
        "gain",
    ):
        assert key in d["learned"]
    for which in ("initial", "terminal"):
        e = d["learned"]["error_estimate"][which]
        assert set(e) == {"total", "statistical", "drift", "discretization", "disagreement", "limited_by"}
        assert 0 < e["total"] < 1e-2 and d["learned"]["gain"][which] in ("pi", "ce")
        # the total is its parts' sum (or the disagreement bound, or the 1e-12 floor)
        parts = e["statistical"] + e["drift"] + e["discretization"]
        assert e["total"] == pytest.approx(max(parts, e["disagreement"], 1e-12), rel=1e-9) or e["total"] >= parts
    assert set(d["learned"]["iterations"]) == {"initial", "terminal"}
    assert len(d["optimal"]["t"]) == 51 and len(d["optimal"]["x"]) == 51
    for which in ("model", "learned"):
        assert set(d["composite"][which]) == {
            "cost",
            "terminal_error",
            "max_state_error",
            "max_control_error",
            "form",
            "t",
            "x",
            "u",
            "warnings",
        }
    assert d["model"]["Kb"][0][0] == pytest.approx(-2.76205, abs=1e-5)
    assert d["learned"]["Pb"][0][0] < 0
    assert png.stat().st_size > 1000


def test_no_learning_omits_learned(tmp_path):
    f = tmp_path / "paper.toml"
    f.write_text(PAPER)
    out = tmp_path / "out.json"
    assert main(["solve", str(f), "--json", str(out), "--no-learning", "--quiet"]) == 0
    d = json.loads(out.read_text())
    assert "learned" not in d and "learned" not in d["composite"]


@pytest.mark.parametrize(
    "text",
    [
        PAPER.replace('A = "[[-(1 + 0.2*tau)]]"', 'A = "[[().__class__]]"'),
        PAPER.replace("epsilon = 0.1", "epsilon = 0.0"),
        PAPER.replace("window = 2.0", "window = 20.0"),
        PAPER.replace("[learning]", "[learning]\nsubsteps = 0"),
        "not toml at all [",
    ],
)
def test_bad_inputs_exit_nonzero_with_one_message(tmp_path, text):
    f = tmp_path / "bad.toml"
    f.write_text(text)
    proc = subprocess.run([sys.executable, "-m", "sprl", "solve", str(f), "--quiet"], capture_output=True, text=True)
    assert proc.returncode == 2
    assert proc.stderr.startswith("sprl: error:")
    assert "Traceback" not in proc.stderr


def test_missing_file_exits_nonzero(tmp_path):
    proc = subprocess.run(
        [sys.executable, "-m", "sprl", "solve", str(tmp_path / "nope.toml")], capture_output=True, text=True
    )
    assert proc.returncode == 2 and "Traceback" not in proc.stderr


def test_reproduce_writes_figures_and_report(tmp_path, capsys):
    assert main(["reproduce", "--out", str(tmp_path)]) == 0
    # what it prints is what the site's getting-started page shows (but the paths and the time)
    printed = capsys.readouterr().out.replace(str(tmp_path), "reproduction")
    page = (Path(__file__).resolve().parents[1] / "docs" / "index.md").read_text(encoding="utf-8")
    shown = re.search(r"```text\n(wrote .*?)```", page, re.S).group(1)
    in_seconds = re.compile(r" in [0-9.]+ s$", re.M)
    assert in_seconds.sub("", printed).strip() == in_seconds.sub("", shown).strip()
    for name in ("figure1.png", "error_vs_epsilon.png", "report.md"):
        assert (tmp_path / name).stat().st_size > 500
    report = (tmp_path / "report.md").read_text()
    assert "0.410" in report and "-2.46" in report and "-2.76205" in report
    assert "true relative error / estimate" in report and "$" not in report  # every placeholder filled


def test_points_below_two_exits_2_with_one_line(tmp_path):
    # Was status 1 (a bare SystemExit with a message).
    f = tmp_path / "paper.toml"
    f.write_text(PAPER)
    proc = subprocess.run(
        [sys.executable, "-m", "sprl", "solve", str(f), "--points", "1", "--quiet"], capture_output=True, text=True
    )
    assert proc.returncode == 2
    assert proc.stderr.startswith("sprl: error:") and "--points" in proc.stderr and "Traceback" not in proc.stderr


def test_version_seed_form_and_trajectories(tmp_path, capsys):
    import sprl

    with pytest.raises(SystemExit) as info:
        main(["--version"])
    assert info.value.code == 0 and capsys.readouterr().out.strip() == f"sprl {sprl.__version__}"
    f = tmp_path / "paper.toml"
    f.write_text(PAPER)
    out = tmp_path / "out.json"
    assert main(["solve", str(f), "--json", str(out), "--seed", "7", "--form", "additive", "--quiet"]) == 0
    d = json.loads(out.read_text())
    assert d["form"] == "additive" and d["learned"]["seed"] == 7
    for key in ("model", "model_replanned", "learned", "learned_replanned"):
        run = d["composite"][key]
        assert run["form"] == ("replanned" if key.endswith("replanned") else "additive")
        assert len(run["t"]) == len(run["x"]) == len(run["u"]) >= 100
        assert run["t"][0] == 0.0 and run["t"][-1] == pytest.approx(d["horizon"])


def test_plot_shows_the_learned_composites_too(tmp_path):
    f = tmp_path / "paper.toml"
    f.write_text(PAPER)
    with_learning, without = tmp_path / "a.png", tmp_path / "b.png"
    assert main(["solve", str(f), "--plot", str(with_learning), "--quiet"]) == 0
    assert main(["solve", str(f), "--plot", str(without), "--no-learning", "--quiet"]) == 0
    assert with_learning.read_bytes() != without.read_bytes()


def test_failed_learning_still_writes_the_model_based_results(tmp_path, capsys):
    f = tmp_path / "paper.toml"
    f.write_text(PAPER.replace("window = 2.0", "window = 2.0\nmax_error = 1e-16\nmax_growth = 0"))
    out = tmp_path / "out.json"
    assert main(["solve", str(f), "--json", str(out), "--quiet"]) == 3
    d = json.loads(out.read_text())
    assert d["learned"]["error"]["type"] == "AccuracyError" and "max_error" in d["learned"]["error"]["message"]
    assert set(d["composite"]) == {"model", "model_replanned"} and d["optimal"]["cost"] > 0
    assert "learned: failed (AccuracyError)" in capsys.readouterr().out


def test_one_failed_regulator_is_reported_beside_the_other(tmp_path, capsys):
    f = tmp_path / "drift.toml"
    f.write_text(
        'epsilon = 0.05\nx0 = [1.0]\nxT = [0.5]\n[coefficients]\nA = "[[-1 + 3*tau**6]]"\nB = [[1.0]]\n'
        "Q = [[1.0]]\nR = [[1.0]]\n[learning]\nmax_error = 1e-6\nmax_growth = 0\n"
    )
    out = tmp_path / "out.json"
    assert main(["solve", str(f), "--json", str(out), "--quiet"]) == 3
    d = json.loads(out.read_text())["learned"]
    assert d["Kb"] is None and d["error_estimate"]["terminal"] is None and d["window"]["terminal"] is None
    assert d["Ka"][0][0] > 0 and d["error_estimate"]["initial"]["total"] <= 1e-6 and d["errors"]["initial"] is None
    assert d["errors"]["terminal"]["type"] == d["error"]["type"] == "AccuracyError"
    assert set(json.loads(out.read_text())["composite"]) == {"model", "model_replanned"}
    printed = capsys.readouterr().out
    assert "learned K_a = [" in printed and "learned K_b: failed (AccuracyError): terminal regulator:" in printed


def test_a_closed_pipe_ends_quietly(tmp_path):
    f = tmp_path / "paper.toml"
    f.write_text(PAPER)
    proc = subprocess.run(
        f"{sys.executable} -m sprl solve {f} --quiet | head -1", shell=True, capture_output=True, text=True, timeout=120
    )
    assert proc.stdout.startswith("problem ") and proc.stderr == ""
    status = subprocess.run(
        ["bash", "-c", f"set -o pipefail; {sys.executable} -m sprl solve {f} --quiet | head -c 10"],
        capture_output=True,
        timeout=120,
    )
    assert status.returncode in (0, 141) and b"Traceback" not in status.stderr


def test_ctrl_c_ends_quietly(tmp_path):
    import signal
    import time

    f = tmp_path / "long.toml"
    f.write_text(PAPER.replace("epsilon = 0.1", "epsilon = 0.0005").replace("window = 2.0", "window = 'auto'"))
    proc = subprocess.Popen(
        [sys.executable, "-m", "sprl", "solve", str(f)], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True
    )
    line = proc.stderr.readline()  # the first progress message: the work has started
    assert "exact optimum" in line
    time.sleep(0.2)
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 130 and "Traceback" not in err and "interrupted" in err


def test_ctrl_c_stops_a_long_rust_phase_within_a_second(tmp_path):
    # A closed loop of 1e8 RK4 steps runs in the core with the GIL released; it polls for signals.
    import signal
    import time

    script = tmp_path / "long.py"
    script.write_text(
        "import sys, sprl\n"
        "p = sprl.paper_example(epsilon=0.01)\n"
        "g = sprl.CompositeGains.from_regulators(sprl.initial_regulator(p), sprl.terminal_regulator(p))\n"
        "print('start', flush=True)\n"
        "try:\n"
        "    sprl.simulate_composite(p, g, step=1e-6)\n"
        "except KeyboardInterrupt:\n"
        "    print('interrupted', flush=True); sys.exit(130)\n"
    )
    proc = subprocess.Popen([sys.executable, str(script)], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    assert proc.stdout.readline().strip() == "start"
    time.sleep(1.0)
    sent = time.perf_counter()
    proc.send_signal(signal.SIGINT)
    out, err = proc.communicate(timeout=30)
    assert proc.returncode == 130 and "interrupted" in out, (out, err)
    assert time.perf_counter() - sent < 1.5


@pytest.mark.parametrize(
    "flags, words",
    [
        (["--plot", "{tmp}/out.unknownext"], "extension"),
        (["--plot", "{tmp}/out"], "extension"),
        (["--json", "{problem}"], "problem file itself"),
        (["--json", "{tmp}"], "not a regular file"),
        (["--plot", "/dev/full"], "not a regular file"),
        (["--json", ""], "needs a file name"),
        (["--json", "{tmp}/no/such/dir/out.json"], "not writable"),
        (["--points", "100000000"], "--points"),
    ],
)
def test_bad_outputs_are_refused_before_any_work(tmp_path, flags, words):
    f = tmp_path / "paper.toml"
    f.write_text(PAPER)
    flags = [v.format(tmp=tmp_path, problem=f) for v in flags]
    proc = subprocess.run(
        [sys.executable, "-m", "sprl", "solve", str(f), *flags], capture_output=True, text=True, timeout=60
    )
    assert proc.returncode == 2 and words in proc.stderr and "Traceback" not in proc.stderr
    assert "exact optimum" not in proc.stderr  # refused before the first phase
    assert f.read_text() == PAPER


def test_json_is_written_atomically_and_strictly(tmp_path, monkeypatch):
    import os

    f = tmp_path / "paper.toml"
    f.write_text(PAPER)
    out = tmp_path / "out.json"
    out.write_text('{"old": true}')
    # A failing write (a full disk) leaves the old file whole.
    real_fsync = os.fsync

    def full_disk(fd):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(os, "fsync", full_disk)
    assert main(["solve", str(f), "--json", str(out), "--quiet", "--no-learning"]) == 2
    assert json.loads(out.read_text()) == {"old": True}
    assert {p.name for p in tmp_path.iterdir()} == {"paper.toml", "out.json"}  # no temporary file left
    monkeypatch.setattr(os, "fsync", real_fsync)
    # Non-finite numbers become null: the file parses with a strict parser.
    big = tmp_path / "big.toml"
    big.write_text(PAPER.replace("x0 = [0.5]", "x0 = [1e150]"))
    code = main(["solve", str(big), "--json", str(out), "--quiet", "--no-learning"])
    if code == 0:
        json.loads(out.read_text(), parse_constant=lambda c: pytest.fail(f"non-strict JSON constant {c}"))


@pytest.mark.parametrize(
    "text, words",
    [
        (PAPER.replace("epsilon = 0.1", "epsilon = " + "9" * 400), "too large"),
        (PAPER.replace("epsilon = 0.1", "epsilon = 1e-320"), "epsilon"),
        (PAPER.replace("epsilon = 0.1", "horizon = true"), "horizon must be a number"),
        (PAPER.replace("epsilon = 0.1", 'horizon = "10"'), "horizon must be a number"),
        (PAPER + "\n".join(f"k{i} = 1" for i in range(3000)), "and 2990 more"),
    ],
)
def test_numbers_and_keys_are_checked_once(tmp_path, text, words):
    f = tmp_path / "bad.toml"
    f.write_text(text)
    proc = subprocess.run(
        [sys.executable, "-m", "sprl", "solve", str(f), "--quiet"], capture_output=True, text=True, timeout=60
    )
    assert proc.returncode == 2 and words in proc.stderr and "Traceback" not in proc.stderr, proc.stderr
    assert len(proc.stderr) < 2000 and proc.stderr.count(str(f)) <= 1


def test_help_is_plain_text_and_names_every_command(capsys):
    with pytest.raises(SystemExit) as info:
        main(["--help"])
    text = capsys.readouterr().out
    assert info.value.code == 0 and "``" not in text
    assert all(f"sprl {command}" in text.replace("\n", " ") for command in ("solve", "sweep", "reproduce"))


def test_solve_saves_the_controllers(tmp_path, capsys):
    import sprl

    f = tmp_path / "paper.toml"
    f.write_text(PAPER)
    out, folder = tmp_path / "out.json", tmp_path / "saved"
    assert main(["solve", str(f), "--json", str(out), "--save", str(folder), "--form", "additive", "--quiet"]) == 0
    d = json.loads(out.read_text())
    for name, key in (("model", "model"), ("learned", "learned")):
        ctrl = sprl.load(folder / f"{name}.npz")
        assert ctrl.form.name == "additive" and ctrl.horizon == pytest.approx(d["horizon"])
        assert ctrl.Ka.tolist() == d[key]["Ka"] and ctrl.Kb.tolist() == d[key]["Kb"]
    assert f"wrote {folder / 'learned.npz'}" in capsys.readouterr().out
    assert main(["solve", str(f), "--save", str(f), "--quiet"]) == 2  # a file, not a folder


def test_written_files_follow_the_umask(tmp_path):
    # The atomic writes went through mkstemp, whose files are 0600 whatever the umask.
    import os

    f = tmp_path / "paper.toml"
    f.write_text(PAPER)
    old = os.umask(0o022)
    try:
        out, fig = tmp_path / "out.json", tmp_path / "out.png"
        assert main(["solve", str(f), "--json", str(out), "--plot", str(fig), "--no-learning", "--quiet"]) == 0
    finally:
        os.umask(old)
    assert oct(out.stat().st_mode & 0o777) == oct(0o644) and oct(fig.stat().st_mode & 0o777) == oct(0o644)


# One problem slow in each phase of `sprl solve` (seconds to minutes if not interrupted).
SLOW_PHASE = {
    "exact optimum": ("horizon = 2e5\nA = '[[-(1 + 0.5*tau)]]'", ["--no-learning"]),
    "learning both regulators": ("horizon = 400.0\nA = [[-1.0]]\n[learning]\ninterval = 1e-4\nwindow = 150.0", []),
    "composites in closed loop": ("horizon = 3e3\nA = '[[-(100 + 10*tau)]]'", ["--no-learning"]),
}


@pytest.mark.parametrize("phase", SLOW_PHASE)
def test_ctrl_c_in_every_phase_exits_130_without_a_traceback(tmp_path, phase):
    import signal
    import time

    body, flags = SLOW_PHASE[phase]
    head, _, learning = body.partition("\n[learning]")
    lines = head.splitlines()
    text = f"{lines[0]}\nx0 = [0.5]\nxT = [0.9]\n[coefficients]\n{lines[1]}\nB = [[1.0]]\nQ = [[1.0]]\nR = [[1.0]]\n"
    if learning:
        text += "[learning]" + learning + "\n"
    f = tmp_path / "slow.toml"
    f.write_text(text)
    proc = subprocess.Popen(
        [sys.executable, "-m", "sprl", "solve", str(f), *flags],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        text=True,
    )
    seen = ""
    deadline = time.time() + 60
    while phase not in seen and time.time() < deadline:
        seen += proc.stderr.readline()
    assert phase in seen, seen
    time.sleep(1.0)  # inside the phase
    proc.send_signal(signal.SIGINT)
    try:
        rest = proc.communicate(timeout=30)[1]
    except subprocess.TimeoutExpired:
        proc.kill()
        raise AssertionError(f"{phase}: Ctrl-C was not honoured within 30 s") from None
    assert proc.returncode == 130, (phase, proc.returncode, rest[-500:])
    assert "interrupted" in rest and "Traceback" not in rest, rest[-500:]
