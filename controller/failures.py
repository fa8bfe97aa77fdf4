"""MAV_CMD_INJECT_FAILURE: which failures the vehicle obeys, and what each does to its inputs.
Pure.

PX4's SITL answers the command in the modules that own each input (SimulatorMavlink and its
FailureInjection for the sensors and the GPS, BatterySimulator for the battery, the actuator
outputs for the motors); quadlink applies each at the same place in its own pipeline:

unit (instance)          type      what the vehicle gets
motor (1-4, 0 all)       off       no command for that rotor: it spins down (PX4: off)
                         slow      the rotor's speed command times sqrt(motor_slow_thrust): that
                                   fraction of the thrust asked (quadlink's; PX4 has no degraded
                                   motor in SITL)
GPS (0, 1)               off       no fix: GPS_RAW_INT without one, arming refused, a flight
                                   lands where it is (PX4: off)
gyro, accel, mag, baro   off       the group's HIL_SENSOR.fields_updated bits cleared and its
(0 all, 1)                         values held at the last sample before the failure: nothing
                                   new for HIGHRES_IMU, the estimator coasting on the held
                                   values, the sensor unhealthy in SYS_STATUS, arming refused
                                   (PX4: the sample is not published)
                         stuck     the last sample before the failure, again and again, flagged
                                   as new (PX4: stuck, the last sample republished)
                         garbage   uniform values over the sensor's range, a function of
                                   (failure_seed, unit, sample time) so that a lockstep flight
                                   repeats exactly (quadlink's; PX4's SITL answers UNSUPPORTED)
battery (0)              off       the pack read as empty: every cell at BAT_V_EMPTY, 0 % left,
                                   so the battery failsafe acts (PX4's BatterySimulator)

Any other unit, type or instance is UNSUPPORTED; `ok` clears what the unit had.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import NamedTuple

import numpy as np

from quadlink.common import mavlink_codec as codec
from quadlink.common import mavlink_enums as mav

U, T = mav.FAILURE_UNITS, mav.FAILURE_TYPES
GYRO, ACCEL, MAG, BARO, GPS = U["gyro"], U["accel"], U["mag"], U["baro"], U["gps"]
BATTERY, MOTOR = U["battery"], U["motor"]
OK, OFF, STUCK, GARBAGE, SLOW = T["ok"], T["off"], T["stuck"], T["garbage"], T["slow"]
UNIT_NAMES = {v: k for k, v in U.items()}
TYPE_NAMES = {v: k for k, v in T.items()}
OBEYED = (GYRO, ACCEL, MAG, BARO, GPS, BATTERY, MOTOR)  # the units any failure is obeyed for

# Each sensor's HIL_SENSOR fields and fields_updated bits, and the range its garbage spans:
# a 2000 deg/s gyro, a 16 g accelerometer, a 4 gauss magnetometer, a 300-1100 hPa barometer
# (its altitude and temperature drawn with it).
SENSORS: dict[int, tuple[tuple[str, ...], int, tuple[tuple[float, float], ...]]] = {
    GYRO: (("xgyro", "ygyro", "zgyro"), codec.GYRO, ((-34.9, 34.9),) * 3),
    ACCEL: (("xacc", "yacc", "zacc"), codec.ACCEL, ((-156.9, 156.9),) * 3),
    MAG: (("xmag", "ymag", "zmag"), codec.MAG, ((-4.0, 4.0),) * 3),
    BARO: (("abs_pressure", "pressure_alt", "temperature"), codec.BARO,
           ((300.0, 1100.0), (-500.0, 9000.0), (-40.0, 85.0))),
}  # fmt: skip
# PX4's pre-arm words for a sensor that delivers nothing ("Preflight Fail: ... missing").
MISSING = {GYRO: "gyro", ACCEL: "accelerometer", MAG: "compass", BARO: "barometer"}


class Failure(NamedTuple):
    unit: int  # FAILURE_UNIT
    kind: int  # FAILURE_TYPE
    instance: int

    def __str__(self) -> str:
        unit = UNIT_NAMES[self.unit]
        which = "" if self.unit == BATTERY else f" {self.instance or 'all'}"
        return f"{unit}{which} {TYPE_NAMES[self.kind]}"


class Failures(NamedTuple):
    """What is failed now."""

    motors_off: frozenset[int] = frozenset()
    motors_slow: frozenset[int] = frozenset()
    gps_off: bool = False
    sensors: tuple[tuple[int, int], ...] = ()  # (unit, FAILURE_TYPE), sorted by unit
    battery_empty: bool = False

    def sensor(self, unit: int) -> int:
        return dict(self.sensors).get(unit, OK)

    @property
    def missing(self) -> tuple[str, ...]:
        """The sensors that deliver nothing, by PX4's pre-arm names."""
        return tuple(MISSING[u] for u, k in self.sensors if k == OFF)


NONE = Failures()


def failure(params: Sequence[float]) -> Failure | None:
    """COMMAND_LONG's param1-3 (unit, type, instance) as a failure the vehicle obeys; None for
    anything else (UNSUPPORTED)."""
    if not all(math.isfinite(p) for p in params[:3]):
        return None
    unit, kind, instance = (round(p) for p in params[:3])
    f = Failure(unit, kind, instance)
    if kind == OK:
        return f if unit in OBEYED and _instance_ok(unit, instance) else None
    if unit == MOTOR:
        return f if kind in (OFF, SLOW) and 0 <= instance <= 4 else None
    if unit == GPS:
        return f if kind == OFF and instance in (0, 1) else None
    if unit == BATTERY:
        return f if kind == OFF and instance == 0 else None
    if unit in SENSORS:
        return f if kind in (OFF, STUCK, GARBAGE) and instance in (0, 1) else None
    return None


def _instance_ok(unit: int, instance: int) -> bool:
    if unit == MOTOR:
        return 0 <= instance <= 4
    return instance == 0 if unit == BATTERY else instance in (0, 1)


def inject(now: Failures, f: Failure) -> Failures:
    """The failures after `f` (a kind of `failure`'s); `ok` clears the unit."""
    if f.unit == MOTOR:
        motors = frozenset({f.instance} if f.instance else {1, 2, 3, 4})
        off, slow = now.motors_off - motors, now.motors_slow - motors
        if f.kind == OFF:
            off |= motors
        elif f.kind == SLOW:
            slow |= motors
        return now._replace(motors_off=off, motors_slow=slow)
    if f.unit == GPS:
        return now._replace(gps_off=f.kind == OFF)
    if f.unit == BATTERY:
        return now._replace(battery_empty=f.kind == OFF)
    rest = tuple((u, k) for u, k in now.sensors if u != f.unit)
    return now._replace(sensors=tuple(sorted(rest + (((f.unit, f.kind),) if f.kind else ()))))


def rotor_speeds(now: Failures, w: Sequence[float], slow_thrust: float) -> tuple[float, ...]:
    """The speed commands [rad/s] the rotors get: off ones none, slow ones the speed giving
    slow_thrust of the thrust asked (thrust goes as w^2, Eq. 2)."""
    k = math.sqrt(slow_thrust)
    return tuple(0.0 if i in now.motors_off else wi * k if i in now.motors_slow else wi
                 for i, wi in enumerate(w, start=1))  # fmt: skip


def sensor_sample(now: Failures, fields: dict[str, float], held: dict[int, tuple[float, ...]],
                  seed: int) -> tuple[dict[str, float], dict[int, tuple[float, ...]]]:  # fmt: skip
    """One HIL_SENSOR's fields (time_usec, the readings, fields_updated) as the failed sensors
    give them, and the samples held for the next (each sensor's last good one)."""
    out, held = dict(fields), dict(held)
    for unit, (names, bits, _) in SENSORS.items():
        kind = now.sensor(unit)
        if kind == OK:
            held[unit] = tuple(fields[n] for n in names)
            continue
        last = held.get(unit, tuple(fields[n] for n in names))
        held[unit] = last
        if kind in (OFF, STUCK):
            out.update(zip(names, last, strict=True))
            if kind == OFF:
                out["fields_updated"] = int(out["fields_updated"]) & ~bits
        else:
            out.update(zip(names, garbage(seed, unit, int(fields["time_usec"])), strict=True))
    return out, held


def garbage(seed: int, unit: int, t_us: int) -> tuple[float, ...]:
    """A failed sensor's garbage at sample time t_us [us]: uniform over its range, drawn from
    (seed, unit, t_us) alone, so that a lockstep flight repeats it exactly."""
    lo, hi = np.array(SENSORS[unit][2]).T
    return tuple(float(v) for v in np.random.default_rng((seed, unit, t_us)).uniform(lo, hi))


def healthy(now: Failures, unit: int) -> bool:
    """Whether the vehicle can tell the sensor works: one that delivers nothing cannot hide it;
    stuck and garbage samples look like samples (PX4 finds them by the estimator's checks)."""
    return now.sensor(unit) != OFF
