"""Preflight calibration in the pure core: at rest, the gyro's and accelerometer's offsets, the
board's tilt and the magnetometer's hard-iron offsets are found from averaged readings, and the
corrected readings are the truth."""

from __future__ import annotations

import math

import pytest

from quadlink.common.frames import rotate_to_body
from quadlink.controller import calibration as cal

G = 9.81
FIELD_NED = (0.2097, 0.0110, 0.4300)  # gauss, [sitl]'s default at home


def run_at_rest(kind: str, o: cal.Offsets, gyro_raw, accel_raw, mag_raw, expected_mag):
    run = cal.Run(kind)
    for _ in range(cal.SAMPLES):
        run = cal.add(run, gyro_raw, accel_raw, mag_raw, expected_mag)
    assert cal.progress(run) == 100
    return cal.result(run, o, G)


def test_gyro_and_accel_offsets_are_the_readings_at_rest_less_the_truth():
    bias_g, bias_a = (0.01, -0.02, 0.005), (0.2, -0.1, 0.15)
    accel = (bias_a[0], bias_a[1], -G + bias_a[2])
    o = run_at_rest("gyro", cal.Offsets(), bias_g, accel, (0.2, 0.0, 0.4), (0.2, 0.0, 0.4))
    o = run_at_rest("accel", o, bias_g, accel, (0.2, 0.0, 0.4), (0.2, 0.0, 0.4))
    assert o.gyro == pytest.approx(bias_g) and o.accel == pytest.approx(bias_a)
    g, a, _ = cal.correct(o, bias_g, accel, (0.2, 0.0, 0.4))
    assert g == pytest.approx((0.0, 0.0, 0.0), abs=1e-12)
    assert a == pytest.approx((0.0, 0.0, -G), abs=1e-12)


def test_the_level_calibration_finds_the_boards_tilt_and_undoes_it():
    """A board rolled 3 deg and pitched -2 deg on a level body reads gravity tilted; level
    finds the tilt, and the corrected specific force points straight down again."""
    roll, pitch = math.radians(3.0), math.radians(-2.0)
    f = rotate_to_body((0.0, 0.0, -G), roll, pitch, 0.0)
    assert cal.board_tilt(f) == pytest.approx((roll, pitch))
    o = run_at_rest("level", cal.Offsets(), (0.0, 0.0, 0.0), f, (0.2, 0.0, 0.4), (0.2, 0.0, 0.4))
    assert o.level == pytest.approx((roll, pitch))
    _, a, _ = cal.correct(o, (0.0, 0.0, 0.0), f, (0.0, 0.0, 0.0))
    assert a == pytest.approx((0.0, 0.0, -G), abs=1e-9)


def test_the_hard_iron_offset_is_found_at_any_heading():
    """Facing 120 deg, the magnetometer reads the Earth's field in the body plus its offset."""
    bias = (0.02, -0.01, 0.03)
    body = rotate_to_body(FIELD_NED, 0.0, 0.0, math.radians(120.0))
    raw = tuple(b + d for b, d in zip(body, bias, strict=True))
    o = run_at_rest("mag", cal.Offsets(), (0.0, 0.0, 0.0), (0.0, 0.0, -G), raw, body)
    assert o.mag == pytest.approx(bias)
    assert cal.correct(o, (0.0, 0.0, 0.0), (0.0, 0.0, -G), raw)[2] == pytest.approx(body)


def test_the_texts_are_the_ones_px4s_parsers_expect():
    assert cal.started("gyro") == "[cal] calibration started: 2 gyro"
    assert cal.progress_text(40) == "[cal] progress <40>"
    assert cal.done("accel") == "[cal] calibration done: accel"
    assert cal.failed("vehicle moved") == "[cal] calibration failed: vehicle moved"
    assert cal.CANCELLED == "[cal] calibration cancelled"
