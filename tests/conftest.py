import numpy as np
import pytest

THIRD_ORDER_A = np.array([[0.0, 1.0, 0.0], [0.0, 0.0, 1.0], [-0.1, -0.5, -0.7]])
THIRD_ORDER_B = np.array([[0.0], [0.0], [1.0]])


@pytest.fixture
def third_order():
    return THIRD_ORDER_A.copy(), THIRD_ORDER_B.copy()


def pytest_terminal_summary(terminalreporter):
    import sys

    fuzz = sys.modules.get("test_fuzz")  # only when the fuzz module ran in this session
    COUNTS = getattr(fuzz, "COUNTS", None)
    if COUNTS:
        terminalreporter.section("fuzz: bad inputs tried per category (each ended in a typed sprl error)")
        for k, v in sorted(COUNTS.items()):
            terminalreporter.write_line(f"{v:6d}  {k}")
        terminalreporter.write_line(f"{sum(COUNTS.values()):6d}  total")
