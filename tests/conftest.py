import numpy as np
import pytest

THIRD_ORDER_A = np.array([[0.0, 1.0, 0.0], [0.0, 0.0, 1.0], [-0.1, -0.5, -0.7]])
THIRD_ORDER_B = np.array([[0.0], [0.0], [1.0]])


@pytest.fixture
def third_order():
    return THIRD_ORDER_A.copy(), THIRD_ORDER_B.copy()
