"""Eq. 32, convergence time and Eq. 29 against hand-computed values."""

from __future__ import annotations

import math

import numpy as np
import pytest

from gcf_mesh.core.metrics import (
    convergence_time,
    convergence_times,
    formation_error,
    lyapunov,
    lyapunov_increases,
)


def test_formation_error_sign_follows_x_e() -> None:
    # Eq. 32: + when the slot is ahead (x_e > 0), - when behind.
    e = formation_error(np.array([[3.0, -3.0, 0.0], [4.0, 4.0, -2.0], [0.0, 0.0, 0.0]]))
    assert e == pytest.approx([5.0, -5.0, 2.0])


def test_convergence_time_is_first_time_after_which_all_stay_inside() -> None:
    t = np.array([0.0, 1.0, 2.0, 3.0, 4.0])
    e = np.array(
        [
            [1.0, 0.05, -2.0],
            [0.5, 0.05, -0.5],
            [0.05, 0.05, 0.09],
            [-0.2, 0.05, 0.0],  # robot 0 leaves the band again at t = 3
            [0.05, 0.05, 0.0],
        ]
    )
    assert convergence_times(t, e, 0.1) == [4.0, 0.0, 2.0]
    assert convergence_time(t, e, 0.1) == 4.0


def test_never_converges_when_last_sample_is_outside() -> None:
    t = np.array([0.0, 1.0, 2.0])
    e = np.array([[0.0, 0.0], [0.0, 0.0], [0.0, 0.5]])
    assert convergence_times(t, e, 0.1) == [0.0, None]
    assert convergence_time(t, e, 0.1) is None


def test_convergence_rejects_bad_arguments() -> None:
    with pytest.raises(ValueError, match="tolerance"):
        convergence_times([0.0], [[0.0]], 0.0)
    with pytest.raises(ValueError, match="shape"):
        convergence_times([0.0, 1.0], [[0.0]], 0.1)


def test_lyapunov_eq29_hand_values() -> None:
    zero = lyapunov(np.zeros((3, 1)), 0.0, k_theta=1.0, k_y=2.0, d=0.01)
    assert zero[0] == 0.0
    # x_e = 1 at t = 0: (1 + 1) * 1/2 * 1^2 = 1.
    assert lyapunov(np.array([[1.0], [0.0], [0.0]]), 0.0, 1.0, 2.0, 0.01)[0] == pytest.approx(1.0)
    # theta_e = pi/2, d = 0, k_theta = 1, k_y = 2, t = ln 1 ... at t = 0:
    # 2 * (0 + (pi/2)^2 / 2 + (1 - 0) / 2) = pi^2 / 4 + 1.
    v = lyapunov(np.array([[0.0], [0.0], [math.pi / 2]]), 0.0, 1.0, 2.0, 0.0)
    assert v[0] == pytest.approx(math.pi**2 / 4 + 1.0)
    # The factor (1 + e^-t) tends to 1.
    v_late = lyapunov(np.array([[1.0], [0.0], [0.0]]), 50.0, 1.0, 2.0, 0.0)
    assert v_late[0] == pytest.approx(0.5)


def test_lyapunov_increases_counts_growth_beyond_round_off() -> None:
    v = np.array([[4.0, 1.0], [3.0, 1.0 + 1e-12], [3.5, 0.5], [1.0, 0.4]])
    assert list(lyapunov_increases(v)) == [1, 0]
