import numpy as np
import pytest

from dcoc import Box, FiniteControls, Grid, Problem


def drift_problem(length=10.0, controls=(0.0,)):
    """x' = x + 1 - u on G = [0, length]: from integer x with u = 0 the exit time is length - x + 1."""
    return Problem(lambda x, u: x + 1.0 - u, Box([0.0], [length]), FiniteControls(np.array(controls)[:, None]),
                   name=f"drift{length:g}")


@pytest.fixture
def drift():
    return drift_problem()


@pytest.fixture
def drift_grid():
    return Grid([np.arange(0.0, 11.0)])
