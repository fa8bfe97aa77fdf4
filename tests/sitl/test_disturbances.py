"""Table 3 windows, harmonic, seeded random and Dryden gusts."""

from __future__ import annotations

from dataclasses import replace
from math import pi, sin

import numpy as np
import pytest

from quadlink.sitl.disturbances import DisturbanceConfig, dryden_gusts, make_disturbance
from quadlink.sitl.params import Table1

P = Table1()


def test_table3_acts_only_inside_its_open_window():
    d = make_disturbance(DisturbanceConfig(kind="table3"), P)
    assert d(5.0) == (0.0, 0.0, 0.0) and d(10.0) == (0.0, 0.0, 0.0)
    assert d(5.001) == (2.0, 0.8, 3.0) and d(9.999) == (2.0, 0.8, 3.0)
    assert d(4.0) == d(11.0) == (0.0, 0.0, 0.0)


def test_harmonic_is_a_sine_per_axis():
    cfg = DisturbanceConfig(
        kind="harmonic",
        harmonic_amplitude=(1.0, 2.0, 3.0),
        harmonic_frequency_hz=(0.5, 1.0, 2.0),
        harmonic_phase_rad=(0.0, pi / 2, 0.0),
    )
    d = make_disturbance(cfg, P)
    assert d(0.25) == pytest.approx((sin(pi / 4), 2 * sin(pi / 2 + pi / 2), 3 * sin(pi)))


def sample(d, t_end, dt):
    return np.array([d(k * dt) for k in range(round(t_end / dt))])


def test_random_is_seeded_and_has_its_variance():
    cfg = DisturbanceConfig(kind="random", random_sigma=(0.5, 0.2, 0.0), random_tau_s=0.5)
    a = sample(make_disturbance(cfg, P), 2000.0, 0.01)
    b = sample(make_disturbance(cfg, P), 2000.0, 0.01)
    assert np.array_equal(a, b)
    assert a.std(axis=0) == pytest.approx([0.5, 0.2, 0.0], rel=0.05, abs=1e-12)
    c = sample(make_disturbance(replace(cfg, seed=1), P), 10.0, 0.01)
    assert not np.array_equal(a[:1000], c)


def test_random_does_not_depend_on_the_query_pattern():
    cfg = DisturbanceConfig(kind="random")
    d1, d2 = make_disturbance(cfg, P), make_disturbance(cfg, P)
    late = d1(30.0)
    sample(d2, 30.0, 0.004)
    assert d2(30.0) == late


def test_dryden_intensities_and_correlation_follow_mil_f_8785c():
    """h = 10 m = 32.8 ft, W20 = 7.7 m/s, V = 5 m/s: sigma_w = 0.77 m/s,
    sigma_u = sigma_v = sigma_w / (0.177 + 0.000823 h)^0.4, L_u = h / (...)^1.2."""
    h_ft = 10.0 / 0.3048
    den = 0.177 + 0.000823 * h_ft
    sigma_w, sigma_u = 0.77, 0.77 / den**0.4
    L_u = h_ft / den**1.2 * 0.3048
    g = dryden_gusts(7.7, 10.0, 5.0, 0.02, np.random.default_rng(3))
    u = sample(g, 4000.0, 0.02)
    assert u.std(axis=0) == pytest.approx([sigma_u, sigma_u, sigma_w], rel=0.07)
    # The u gust is first order: its autocorrelation at lag L_u / V is 1/e.
    lag = round(L_u / 5.0 / 0.02)
    x = u[:, 0] - u[:, 0].mean()
    rho = np.dot(x[:-lag], x[lag:]) / np.dot(x, x)
    assert rho == pytest.approx(np.exp(-1.0), abs=0.06)


def test_dryden_wind_enters_through_the_drag():
    """Mean wind W along +x gives d1 = k1 W / m on average, nothing on y and z on average."""
    cfg = DisturbanceConfig(kind="dryden", mean_wind_m_s=5.0, wind_dir_deg=0.0)
    d = sample(make_disturbance(cfg, P), 600.0, 0.05)
    assert d.mean(axis=0) == pytest.approx([P.k1 * 5.0 / P.m, 0.0, 0.0], abs=0.03)
