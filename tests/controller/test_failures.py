"""controller.failures: what MAV_CMD_INJECT_FAILURE can fail, and what each failure does to the
vehicle's inputs (a HIL_SENSOR, the rotor commands)."""

from __future__ import annotations

import math

import pytest

from quadlink.controller import failures as fl
from quadlink.controller.battery import Battery, emptied
from quadlink.controller.commander import arming_refusal
from quadlink.controller.params import BatteryConfig

NAN = math.nan


def sample(t_us: int, k: float = 0.0) -> dict[str, float]:
    """A HIL_SENSOR's fields at hover, shifted by k (a reading that moves)."""
    return dict(time_usec=t_us, xacc=k, yacc=0.0, zacc=-9.81 + k, xgyro=0.01 * k, ygyro=0.0,
                zgyro=0.0, xmag=0.2, ymag=0.0, zmag=0.4 + k, abs_pressure=950.0 + k,
                diff_pressure=0.0, pressure_alt=488.0 - k, temperature=15.0,
                fields_updated=0x1FFF)  # fmt: skip


@pytest.mark.parametrize(("params", "want"), [
    ((101, 1, 2), "motor 2 off"), ((101, 5, 0), "motor all slow"), ((101, 0, 3), "motor 3 ok"),
    ((4, 1, 0), "gps all off"), ((0, 2, 1), "gyro 1 stuck"), ((1, 3, 0), "accel all garbage"),
    ((2, 1, 0), "mag all off"), ((3, 2, 0), "baro all stuck"), ((100, 1, 0), "battery off"),
])  # fmt: skip
def test_the_failures_obeyed(params, want):
    assert str(fl.failure(params)) == want


@pytest.mark.parametrize("params", [
    (101, 1, 5), (101, 2, 1), (4, 2, 0), (4, 1, 2), (0, 1, 2), (0, 4, 0), (100, 1, 1),
    (100, 2, 0), (5, 1, 0), (102, 1, 0), (NAN, 1, 0), (0, math.inf, 0),
])  # fmt: skip
def test_anything_else_is_unsupported(params):
    assert fl.failure(params) is None


def test_ok_clears_what_the_unit_had_and_nothing_else():
    f = fl.NONE
    for p in ((101, 1, 1), (101, 5, 2), (4, 1, 0), (0, 2, 0), (3, 1, 0), (100, 1, 0)):
        f = fl.inject(f, fl.failure(p))
    assert f == fl.Failures(frozenset({1}), frozenset({2}), True,
                            ((fl.GYRO, fl.STUCK), (fl.BARO, fl.OFF)), True)  # fmt: skip
    assert f.missing == ("barometer",)
    f = fl.inject(fl.inject(f, fl.failure((101, 0, 0))), fl.failure((3, 0, 0)))
    assert (f.motors_off, f.motors_slow, f.sensors) == (frozenset(), frozenset(),
                                                        ((fl.GYRO, fl.STUCK),))  # fmt: skip
    assert f.gps_off and f.battery_empty and f.missing == ()


def test_a_slow_motor_gives_the_fraction_of_the_thrust_asked_and_an_off_one_none():
    f = fl.inject(fl.inject(fl.NONE, fl.failure((101, 1, 1))), fl.failure((101, 5, 3)))
    w = fl.rotor_speeds(f, (400.0, 400.0, 400.0, 400.0), 0.5)
    assert w[0] == 0.0 and w[1] == w[3] == 400.0
    assert (w[2] / 400.0) ** 2 == pytest.approx(0.5)  # thrust ~ w^2 (Eq. 2)
    assert fl.rotor_speeds(fl.NONE, (1.0, 2.0, 3.0, 4.0), 0.5) == (1.0, 2.0, 3.0, 4.0)


def test_an_off_sensor_delivers_nothing_new_and_says_so_in_fields_updated():
    f = fl.inject(fl.NONE, fl.failure((3, 1, 0)))  # the barometer off
    held = {}
    out, held = fl.sensor_sample(fl.NONE, sample(1000), held, 0)
    assert out == sample(1000)
    out, held = fl.sensor_sample(f, sample(2000, 1.0), held, 0)
    assert out["fields_updated"] & 0x1A00 == 0 and out["fields_updated"] & 0x1FF == 0x1FF
    assert out["abs_pressure"] == 950.0 and out["pressure_alt"] == 488.0  # held
    assert out["xacc"] == 1.0  # the other sensors go on


def test_a_stuck_sensor_repeats_its_last_sample_before_the_failure_flagged_new():
    f = fl.inject(fl.NONE, fl.failure((0, 2, 0)))
    _, held = fl.sensor_sample(fl.NONE, sample(1000, 0.5), {}, 0)
    for t in (2000, 3000, 4000):
        out, held = fl.sensor_sample(f, sample(t, t * 1e-3), held, 0)
        assert (out["xgyro"], out["fields_updated"]) == (0.005, 0x1FFF)
        assert out["xacc"] == t * 1e-3


def test_garbage_spans_the_range_and_repeats_exactly_for_a_seed():
    f = fl.inject(fl.NONE, fl.failure((1, 3, 0)))
    runs = [[fl.sensor_sample(f, sample(t), {}, seed)[0]["xacc"] for t in range(0, 400_000, 1000)]
            for seed in (7, 7, 8)]  # fmt: skip
    assert runs[0] == runs[1] and runs[0] != runs[2]
    assert max(map(abs, runs[0])) <= 16 * 9.81 and max(runs[0]) - min(runs[0]) > 200.0


def test_a_missing_sensor_refuses_arming_as_px4_says_it():
    s = (0.0,) * 12
    assert arming_refusal(True, s, True, False) is None
    assert arming_refusal(True, s, True, False, ("gyro",)) == "pre-arm: gyro missing"


def test_an_empty_battery_reads_every_cell_at_its_empty_voltage():
    b = BatteryConfig()
    e = emptied(Battery(soc=0.8, voltage=16.2, current=20.0), b)
    assert e.soc == 0.0 and e.voltage == pytest.approx(b.cells * b.v_empty) and e.current == 20.0
