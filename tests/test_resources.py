"""Every resource cap refuses before the work, with a typed error naming what to change (issue 25: only
``--points`` had a test). Each case must raise within a second: the budget is estimated, not discovered."""

import time
from pathlib import Path

import numpy as np
import pytest

import sprl
from sprl.pipeline import run_problem
from sprl.problem_file import load_problem


def paper_gains(p):
    return sprl.CompositeGains.from_regulators(sprl.initial_regulator(p), sprl.terminal_regulator(p))


CAPS = {
    # option or budget: (the call, words the message must contain)
    "substeps <= 1e6": (lambda: sprl.LearningOptions(substeps=2_000_000), "substeps"),
    "sines <= 1e5": (lambda: sprl.LearningOptions(sines=200_000), "sines"),
    "episode steps <= 1e8": (
        lambda: sprl.explore(
            sprl.paper_example(horizon=1000.0), sprl.LearningOptions(interval=1e-3, substeps=200_000), t1=1000.0
        ),
        "1e8",
    ),
    # 1e7 rows of 10 steps (sprl solve on the paper example with interval = 1e-6): 45 s of simulation,
    # then 110 s of learning.
    "episode simulation <= 60 s": (
        lambda: sprl.explore(sprl.paper_example(horizon=10.0), sprl.LearningOptions(interval=1e-6), t1=10.0),
        "budget of 60 s",
    ),
    # The same through simulated samples (measurement noise): half of it ran 30 s.
    "episode simulation <= 60 s, sampled": (
        lambda: sprl.explore(
            sprl.paper_example(horizon=10.0), sprl.LearningOptions(interval=1e-6, measurement_noise=1e-3), t1=10.0
        ),
        "budget of 60 s",
    ),
    "episode data <= 4 GiB": (
        lambda: sprl.explore(
            sprl.paper_example(horizon=1000.0), sprl.LearningOptions(interval=1e-5, substeps=1), t1=1000.0
        ),
        "GiB",
    ),
    # 240 states: 29 160 unknowns, so the fewest rows policy iteration can use are 51 GiB whatever the window.
    "rows for the unknowns <= 4 GiB": (
        lambda: sprl.explore(sprl.Plant.from_matrices(-np.eye(240), np.ones((240, 1))), t1=1.0, x0=np.ones(240)),
        "reduce the plant's order",
    ),
    # 10 000 rows of 200 states: n(n+1)/2 = 20 100 products per row, about 6.5 GB of rows from 32 MB of samples.
    "recorded rows <= 4 GiB": (
        lambda: sprl.rows_from_samples(
            np.arange(20_001) * 1e-3, np.sin(np.arange(20_001)[:, None] * 1e-3 + np.arange(200)), np.ones(20_001)
        ),
        "GiB",
    ),
    # Each evaluation costs a term per degree, in every RK4 stage: 1e6 terms made a closed loop take 27 s.
    "polynomial degree <= 1000": (
        lambda: sprl.Problem.create(
            {"polynomial": [[[-1.0]]] + [[[1e-9]]] * 1001}, 1.0, 1.0, 1.0, horizon=10.0, x0=[0.5], xT=[0.9]
        ),
        "degree 1001",
    ),
    "closed-loop steps <= 1e8": (
        lambda: sprl.simulate_composite(
            sprl.paper_example(epsilon=0.1), paper_gains(sprl.paper_example(epsilon=0.1)), step=1e-8
        ),
        "1e8",
    ),
    "exact-solver steps <= 4e6": (
        lambda: sprl.solve_exact(
            # Time-varying (constant coefficients take the closed form, which has no steps to count), with a
            # slow layer (36/μ, μ ≈ 0.14) longer than the horizon, so no middle the frozen roots could carry,
            # and a -1e6 mode that sets the step (1.8e-8 over T = 100).
            sprl.Problem.create(
                lambda t: [[-1e6 * (1 + 0.1 * t), 0.0], [0.0, -0.1]],
                [[1.0], [0.1]],
                np.eye(2),
                [[1.0]],
                horizon=100.0,
                x0=[1.0, 1.0],
                xT=[0.0, 0.0],
            )
        ),
        "budget",
    ),
    # A Python-level reference: T = 1e4 took 5.9 s, so T = 1e6 about 10 minutes.
    "solve_ivp reference steps <= 6e4": (
        lambda: sprl.solve_exact(sprl.paper_example(horizon=1e6), method="solve_ivp"),
        "method='rk4'",
    ),
    # 1e9 points: an 8 GB time grid before any check, and the process was killed by the OOM killer.
    "exact-solution points <= 1e6": (lambda: sprl.solve_exact(sprl.paper_example(epsilon=0.1), points=10**9), "points"),
    "solve_bvp nodes <= 1e6": (
        lambda: sprl.solve_bvp_reference(sprl.paper_example(epsilon=0.1), max_nodes=10**10),
        "max_nodes",
    ),
    "closed-loop points <= 1e6": (
        lambda: sprl.simulate_composite(
            sprl.paper_example(epsilon=0.1), paper_gains(sprl.paper_example(epsilon=0.1)), points=10**7
        ),
        "points",
    ),
}


@pytest.mark.parametrize("cap", CAPS)
def test_each_cap_refuses_promptly_and_names_the_option(cap):
    call, word = CAPS[cap]
    start = time.perf_counter()
    with pytest.raises(sprl.InvalidArgumentError) as info:
        call()
    assert time.perf_counter() - start < 1.0, cap
    assert word in str(info.value) and len(str(info.value)) <= sprl.errors.MAX_MESSAGE


def test_a_problem_file_over_16_mib_is_refused(tmp_path):
    path = tmp_path / "big.toml"
    path.write_text("horizon = 10.0\n# " + "x" * (17 << 20) + "\n", encoding="utf-8")
    with pytest.raises(sprl.ProblemFileError, match="MiB"):
        load_problem(path)


def test_the_replanned_tables_have_a_budget():
    # A terminal layer that stays above rounding for a long time on a fine step: its tables would exceed
    # 256 MiB, so the replanned form refuses and names the feedback form.
    p = sprl.Problem.create(
        np.diag([-1e-3, -2.0]), np.eye(2), np.eye(2), np.eye(2) * 1e6, horizon=1e5, x0=[1.0, 1.0], xT=[0.0, 0.0]
    )
    with pytest.raises(sprl.InvalidArgumentError, match="MiB"):
        sprl.simulate_composite(p, paper_gains(p), form="replanned", step=1e-3)


def test_the_replanned_tables_budget_is_checked_before_the_run_does_its_work():
    # sprl solve on a problem whose replanned tables cannot fit refused only after the exact solve and the
    # learning (n = 100, T = 50: after 290 s); the budget now comes with the closed loop's grid.
    p = sprl.Problem.create(
        np.diag([-1e-3, -2.0]), np.eye(2), np.eye(2), np.eye(2) * 1e6, horizon=1e5, x0=[1.0, 1.0], xT=[0.0, 0.0]
    )
    start = time.perf_counter()
    with pytest.raises(sprl.InvalidArgumentError, match="MiB"):
        run_problem(p, composites={"model": ("model", "replanned")})
    assert time.perf_counter() - start < 1.0


def test_an_allocation_failure_is_a_memory_error_not_an_abort():
    # Under an address-space limit the episode's buffers cannot all be allocated: Rust's default would
    # abort the process (SIGABRT); the core checks the episode's bytes against what the limit leaves
    # (sprl-core's memory::headroom) and raises OutOfMemoryError (a MemoryError) naming both.
    import subprocess
    import sys

    code = """
import re, resource, sprl
vm = int(re.search(r"VmSize:\\s+(\\d+) kB", open("/proc/self/status").read()).group(1)) * 1024
resource.setrlimit(resource.RLIMIT_AS, (vm + (512 << 20), vm + (512 << 20)))
try:
    sprl.explore(sprl.paper_example(horizon=1000.0), sprl.LearningOptions(interval=1e-4, substeps=1), t1=1000.0)
    print("allocated")
except sprl.OutOfMemoryError as exc:
    print("raised", isinstance(exc, MemoryError), exc.bytes > exc.available, "machine has" in str(exc))
"""
    if not Path("/proc/self/status").exists():
        pytest.skip("needs Linux's /proc")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr[-500:]
    assert out.stdout.split() == ["raised", "True", "True", "True"]


LEARNING_PEAK_CHILD = """
import json, re, resource, sys
import numpy as np
import sprl
n, rows, window, noise, gain = int(sys.argv[1]), int(sys.argv[2]), sys.argv[3], float(sys.argv[4]), sys.argv[5]
m = n // 4 + 1
rng = np.random.default_rng(100 + n)
A = rng.normal(size=(n, n)) / np.sqrt(n) - 1.5 * np.eye(n)
B = rng.normal(size=(n, m))
Q, R = np.eye(n), np.eye(m)
T = rows * 0.01
p = sprl.Problem.create(A, B, Q, R, horizon=4 * T, x0=np.ones(n), xT=np.zeros(n))
o = sprl.LearningOptions(window="auto" if window == "auto" else T, max_window=T, max_error=float("inf"),
                         measurement_noise=noise, gain=gain)
ep = sprl.explore(p, o, t1=T)
status = lambda key: int(re.search(key + r":\\s+(\\d+) kB", open("/proc/self/status").read()).group(1)) * 1024
held = status("VmRSS")
try:
    open("/proc/self/clear_refs", "w").write("5")  # VmHWM := VmRSS: the peak from here on is learning's
except OSError:
    print("null")  # a sandbox without it: the peak cannot be measured
    sys.exit(0)
sprl.learn_regulator(ep, Q=Q, R=R, options=o)
peak = status("VmHWM") - held
vm = status("VmSize")
resource.setrlimit(resource.RLIMIT_AS, (vm + (64 << 20), resource.RLIM_INFINITY))
try:
    sprl.learn_regulator(ep, Q=Q, R=R, options=o)
    budget = available = None
except sprl.OutOfMemoryError as exc:
    budget, available = exc.bytes, exc.available
if budget is None:
    print(json.dumps(dict(peak=peak, budget=None, available=None)))
    sys.exit(0)
# Room for the budget and the reserve it keeps back: learning must then fit (an abort fails the test).
resource.setrlimit(resource.RLIMIT_AS, (vm + budget + (288 << 20), resource.RLIM_INFINITY))
sprl.learn_regulator(ep, Q=Q, R=R, options=o)
print(json.dumps(dict(peak=peak, budget=budget, available=available)))
"""


@pytest.mark.parametrize(
    "case",
    [
        # n, rows, window, measurement noise, gain: the fixed window, the auto search (its prefixes and
        # their halves), instruments under noise (the largest peak measured, 0.70 of the budget), n = 1 and
        # 20. The long auto search is a noisy one: on clean data the search stops at its floor after a few
        # windows (n = 2, 50 000 rows: a peak of 5 MB against a budget of 74 MB), which says nothing of
        # the longest window the budget must cover. At n = 20 that is PI's gain, fitted on every window:
        # with "auto" it trails hopelessly on its first, and the windows CE alone fits copy only the pair's
        # part of the rows (a peak of 18 MB against the 250 MB PI's windows could take). At n = 30 on 4 000
        # rows PI cannot be fitted (its first window, 2 820 rows, has no doubling), and the budget is of the
        # pair's part and its regressions alone (peak 30 MB, budget 57 MB; 1.03 times a budget without the
        # regressions).
        (30, 4000, "auto", 0.0, "auto"),
        (5, 8000, "fixed", 0.0, "auto"),
        (2, 50000, "auto", 1e-3, "auto"),
        (1, 100000, "auto", 1e-3, "auto"),
        (10, 8000, "auto", 1e-3, "auto"),
        (20, 4000, "auto", 0.0, "pi"),
    ],
    ids=lambda c: "-".join(map(str, c)),
)
def test_learning_peak_memory_is_within_its_budget(case):
    # The budget learning checks before its work (sprl-core's LEARNING_PEAK times the window's bytes) is
    # measured against the process's real peak above the rows it holds (VmHWM after resetting it): the
    # budget must cover the peak (the episode budget of wave 2 was 3.4 times below it) and stay within 6
    # times of it (measured 2.2-3.9 times on these cases, 5.0 on a fixed noisy window of 16 000 rows), so
    # that it refuses only what could not fit. Under an
    # address-space limit below the budget learning raises OutOfMemoryError before the work; with room for
    # the budget it completes, where an allocation beyond the budget would abort the child.
    import json
    import subprocess
    import sys

    if not Path("/proc/self/clear_refs").exists():
        pytest.skip("needs Linux's /proc")
    args = [sys.executable, "-c", LEARNING_PEAK_CHILD, *map(str, case)]
    out = subprocess.run(args, capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr[-800:]
    got = json.loads(out.stdout)
    if got is None:
        pytest.skip("/proc/self/clear_refs cannot be written here")
    assert got["budget"] is not None, "learning was not refused under a limit below its budget"
    assert got["available"] < got["budget"]
    assert got["peak"] <= got["budget"] <= 6 * got["peak"], got


PIPELINE_UNDER_LIMIT_CHILD = """
import re, resource, sys
import numpy as np
import sprl
n, extra = 10, int(sys.argv[1]) << 20
rng = np.random.default_rng(110)
A = rng.normal(size=(n, n)) / np.sqrt(n) - 1.5 * np.eye(n)
B = rng.normal(size=(n, 3))
p = sprl.Problem.create(A, B, np.eye(n), np.eye(3), horizon=200.0, x0=np.ones(n), xT=np.zeros(n))
vm = int(re.search(r"VmSize:\\s+(\\d+) kB", open("/proc/self/status").read()).group(1)) * 1024
resource.setrlimit(resource.RLIMIT_AS, (vm + extra, resource.RLIM_INFINITY))
try:
    print("learned", sprl.learn_regulators(p).complete)
except sprl.OutOfMemoryError as exc:
    print("refused", exc.bytes > exc.available)
"""


@pytest.mark.parametrize("extra_mib", [300, 450, 600, 750, 1000])
def test_learning_both_regulators_under_an_address_space_limit_refuses_or_learns(extra_mib):
    # Exploration, the terminal side's reversed rows and each side's learning check their bytes against
    # what the limit leaves before the work: at every limit (measured: refused up to 600 MiB above the
    # interpreter, learned from 620) the call returns or raises OutOfMemoryError, never aborts.
    import subprocess
    import sys

    if not Path("/proc/self/status").exists():
        pytest.skip("needs Linux's /proc")
    args = [sys.executable, "-c", PIPELINE_UNDER_LIMIT_CHILD, str(extra_mib)]
    out = subprocess.run(args, capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr[-800:]
    assert out.stdout.split() in (["learned", "True"], ["refused", "True"]), out.stdout
