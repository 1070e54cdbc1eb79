"""Linearized van der Pol oscillator, Section 3.4.1.1, (3.21)-(3.22): linearized about x_lin = [1.5, 2], Euler
with Delta t = 0.015 s, the disturbance [0, 0.05 sin(2 pi t Delta t)], u in [-12, 12], G = [1, 2] x [1, 3],
x0 = [1, 3]."""

from __future__ import annotations

import numpy as np

from ..sets import Box

DT = 0.015
A = np.array([[1.0, 0.015], [-0.105, 0.9812]])
B = np.array([[0.0], [0.015]])
X0 = np.array([1.0, 3.0])


def vdp_linear_disturbance(t):
    return np.array([0.0, 0.05 * np.sin(2 * np.pi * t * DT)])


def vdp_linear_model():
    from ..mathprog.linear_model import LinearDCOC

    return LinearDCOC(A, B, Box([1.0, 1.0], [2.0, 3.0]), Box([-12.0], [12.0]), vdp_linear_disturbance,
                      name="vdp-linear")
