"""Barometer (ISA), magnetometer and noise models."""

from __future__ import annotations

from math import pi

import numpy as np
import pytest

from quadlink.sitl.sensors import (
    SensorNoise,
    isa_altitude_m,
    isa_pressure_hpa,
    isa_temperature_c,
    magnetometer,
    noisy,
)


def test_isa_sea_level_and_1000_m():
    assert isa_pressure_hpa(0.0) == pytest.approx(1013.25)
    assert isa_pressure_hpa(1000.0) == pytest.approx(898.75, abs=0.05)  # ICAO table
    assert isa_temperature_c(1000.0) == pytest.approx(8.5)
    assert isa_altitude_m(isa_pressure_hpa(488.0)) == pytest.approx(488.0, abs=1e-6)


def test_magnetometer_turns_with_the_vehicle():
    field = (0.2, 0.0, 0.4)  # NED: north and down
    assert magnetometer(field, 0.0, 0.0, 0.0) == pytest.approx(field)
    # Facing east (yaw 90 deg), north is on the body's left: -y in FRD.
    assert magnetometer(field, 0.0, 0.0, pi / 2) == pytest.approx((0.0, -0.2, 0.4), abs=1e-12)


def test_noise_is_off_by_default_and_seeded_when_on():
    assert SensorNoise().off
    v = (1.0, 2.0, 3.0)
    assert noisy(v, 0.0, (0.0, 0.0, 0.0), None) == v
    a = [noisy(v, 0.1, (0.5, 0.0, 0.0), np.random.default_rng(4)) for _ in range(3)]
    assert a[0] == a[1] == a[2]  # the same seed, the same draw
    rng = np.random.default_rng(5)
    xs = np.array([noisy(v, 0.1, (0.5, 0.0, 0.0), rng) for _ in range(20000)])
    assert xs.mean(axis=0) == pytest.approx((1.5, 2.0, 3.0), abs=0.005)
    assert xs.std(axis=0) == pytest.approx((0.1, 0.1, 0.1), rel=0.03)


def test_isa_is_finite_far_above_the_troposphere():
    """A runaway climb must not make the barometer complex (the troposphere formula's base
    reaches zero at 44 km)."""
    assert 0.0 <= isa_pressure_hpa(50_000.0) < 1e-6
