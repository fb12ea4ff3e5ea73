"""Every resource cap refuses before the work, with a typed error naming what to change (issue 25: only
``--points`` had a test). Each case must raise within a second: the budget is estimated, not discovered."""

import time
from pathlib import Path

import numpy as np
import pytest

import sprl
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
            # Time-varying: constant coefficients take the closed form, which has no steps to count.
            sprl.Problem.create(
                lambda t: [[-1e6 * (1 + 0.1 * t)]], [[1.0]], [[1.0]], [[1.0]], horizon=1e4, x0=[1.0], xT=[0.0]
            )
        ),
        "budget",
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


def test_an_allocation_failure_is_a_memory_error_not_an_abort():
    # Under an address-space limit the episode's buffers cannot all be allocated: Rust's default would
    # abort the process (SIGABRT); the core's checked allocations raise OutOfMemoryError (a MemoryError).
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
    print("raised", isinstance(exc, MemoryError), exc.bytes > 0, "GB buffer" in str(exc))
"""
    if not Path("/proc/self/status").exists():
        pytest.skip("needs Linux's /proc")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr[-500:]
    assert out.stdout.split() == ["raised", "True", "True", "True"]
