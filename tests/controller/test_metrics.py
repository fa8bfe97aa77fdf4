"""Metrics on signals whose answers are known in closed form."""

from __future__ import annotations

from math import exp, log, pi, sqrt

import numpy as np
import pytest

from quadlink.controller.metrics import axis_metrics, settling_time


def test_exponential_settles_at_ln50_and_ln20():
    t = np.arange(0, 10, 1e-3)
    e = 5.0 * np.exp(-t)
    assert settling_time(t, e, 0.02 * 5.0) == pytest.approx(log(50), abs=2e-3)
    assert settling_time(t, e, 0.05 * 5.0) == pytest.approx(log(20), abs=2e-3)


def test_unsettled_signal_is_infinite():
    t = np.arange(0, 5, 1e-2)
    assert settling_time(t, np.sin(t) + 2.0, 0.1) == np.inf


def test_second_order_overshoot():
    """Step of wn^2 / (s^2 + 2 zeta wn s + wn^2): overshoot exp(-zeta pi / sqrt(1 - zeta^2))."""
    zeta, wn = 0.5, 2.0
    t = np.arange(0, 15, 1e-3)
    wd = wn * sqrt(1 - zeta**2)
    y = 1 - np.exp(-zeta * wn * t) * (np.cos(wd * t) + zeta / sqrt(1 - zeta**2) * np.sin(wd * t))
    m = axis_metrics(t, 3.0 * y, np.full_like(t, 3.0), (0.0,), None)
    assert m.overshoot_pct == pytest.approx(100 * exp(-zeta * pi / sqrt(1 - zeta**2)), rel=1e-3)


def test_segments_stop_where_a_disturbance_starts():
    t = np.arange(0, 10, 1e-2)
    y = np.where(t < 5, 1 - np.exp(-3 * t), 0.5)  # settles, then is pushed off at 5 s
    m = axis_metrics(t, y, np.ones_like(t), (0.0,), (5.0, 8.0))
    assert m.settling_2 == pytest.approx(log(50) / 3, abs=0.02)
    assert m.max_disturbed_deviation == pytest.approx(0.5)
