"""Preflight calibration (MAV_CMD_PREFLIGHT_CALIBRATION) of the simulated IMU and magnetometer at
rest, reported as PX4's commander reports it: the "[cal] ..." STATUSTEXTs QGroundControl and
MAVSDK parse (PX4's calibration_messages.h). Pure.

At rest the truth is known: no rotation, the specific force (0, 0, -g) in the level body's FRD
axes, the Earth's field ([sitl] mag_field_ned_gauss) rotated into the body at its attitude.
Each calibration averages SAMPLES readings and takes the difference from it:

- gyro: the offsets (PX4's CAL_GYRO0_[XYZ]OFF) [rad/s];
- accel: the offsets (CAL_ACC0_[XYZ]OFF) [m/s^2]. One orientation suffices here, since the
  simulated vehicle rests level on flat ground; a real one is turned onto its six sides;
- level: the board's roll and pitch against the body (SENS_BOARD_X_OFF, _Y_OFF) [rad], from the
  tilt of the accel readings with their offsets removed; at rest a tilt and an accel offset
  across it read the same, so calibrate the accel first, as PX4's setup order does;
- mag: the hard-iron offsets (CAL_MAG0_[XYZ]OFF) [gauss] against the field expected at the
  vehicle's attitude; a real one is rotated through every orientation.

Readings are corrected as PX4 corrects them: the offsets subtracted in the sensor's axes, then
the board's rotation undone.
"""

from __future__ import annotations

from math import atan2, degrees, hypot
from typing import NamedTuple

from quadlink.common.frames import euler_to_frd_ned, rotate_to_body, rotate_to_world

Vec3 = tuple[float, float, float]
ZERO: Vec3 = (0.0, 0.0, 0.0)
KINDS = ("gyro", "accel", "level", "mag")
SAMPLES = 500  # readings averaged: 2 s at the 250 Hz HIL rate
AT_REST_RAD_S, AT_REST_M_S = 0.02, 0.05  # moving more than this fails the calibration


class Offsets(NamedTuple):
    """What the calibrations found; zero until one has run."""

    gyro: Vec3 = ZERO
    accel: Vec3 = ZERO
    mag: Vec3 = ZERO
    level: tuple[float, float] = (0.0, 0.0)  # the board's roll, pitch [rad]


NONE = Offsets()  # nothing calibrated: readings pass as they are


class Run(NamedTuple):
    """A calibration under way: the sums of the raw readings so far, and of the field expected."""

    kind: str
    n: int = 0
    gyro: Vec3 = ZERO
    accel: Vec3 = ZERO
    mag: Vec3 = ZERO
    expected_mag: Vec3 = ZERO
    reported: int = 0  # the last progress reported [%]


def _add(a: Vec3, b: Vec3) -> Vec3:
    return (a[0] + b[0], a[1] + b[1], a[2] + b[2])


def _sub(a: Vec3, b: Vec3) -> Vec3:
    return (a[0] - b[0], a[1] - b[1], a[2] - b[2])


def _mean(a: Vec3, n: int) -> Vec3:
    return (a[0] / n, a[1] / n, a[2] / n)


def correct(o: Offsets, gyro: Vec3, accel: Vec3, mag: Vec3) -> tuple[Vec3, Vec3, Vec3]:
    """Raw readings (sensor axes, FRD) as the body's: offsets off, the board's rotation undone."""
    roll, pitch = o.level
    return tuple(rotate_to_world(_sub(r, off), roll, pitch, 0.0) for r, off in  # type: ignore[return-value]
                 ((gyro, o.gyro), (accel, o.accel), (mag, o.mag)))  # fmt: skip


def add(run: Run, gyro: Vec3, accel: Vec3, mag: Vec3, expected_mag: Vec3) -> Run:
    """One more set of raw readings, with the field the body should read now."""
    return run._replace(n=run.n + 1, gyro=_add(run.gyro, gyro), accel=_add(run.accel, accel),
                        mag=_add(run.mag, mag),
                        expected_mag=_add(run.expected_mag, expected_mag))  # fmt: skip


def progress(run: Run) -> int:
    """How far the calibration is [%]."""
    return min(100, 100 * run.n // SAMPLES)


def board_tilt(f: Vec3) -> tuple[float, float]:
    """The roll and pitch [rad] of axes that read the specific force f at rest (FRD)."""
    return atan2(-f[1], -f[2]), atan2(f[0], hypot(f[1], f[2]))


def result(run: Run, o: Offsets, g: float) -> Offsets:
    """The offsets after a finished run of run.kind; the others as they were."""
    n, (roll, pitch) = run.n, o.level
    if run.kind == "gyro":
        return o._replace(gyro=_mean(run.gyro, n))
    if run.kind == "accel":  # the truth in the sensor's axes: the board's rotation applied
        truth = rotate_to_body((0.0, 0.0, -g), roll, pitch, 0.0)
        return o._replace(accel=_sub(_mean(run.accel, n), truth))
    if run.kind == "level":
        return o._replace(level=board_tilt(_sub(_mean(run.accel, n), o.accel)))
    expected = rotate_to_body(_mean(run.expected_mag, n), roll, pitch, 0.0)
    return o._replace(mag=_sub(_mean(run.mag, n), expected))


def at_rest(s: tuple[float, ...]) -> bool:
    """The state s is at rest (calibrations need it)."""
    return (max(abs(c) for c in s[9:12]) < AT_REST_RAD_S
            and max(abs(c) for c in s[6:9]) < AT_REST_M_S)  # fmt: skip


# PX4's texts (calibration_messages.h): QGroundControl's and MAVSDK's parsers read them.
def started(kind: str) -> str:
    return f"[cal] calibration started: 2 {kind}"


def progress_text(percent: int) -> str:
    return f"[cal] progress <{percent}>"


def done(kind: str) -> str:
    return f"[cal] calibration done: {kind}"


def failed(why: str) -> str:
    return f"[cal] calibration failed: {why}"


CANCELLED = "[cal] calibration cancelled"


UNITS = {"gyro": "rad/s", "accel": "m/s^2", "mag": "gauss", "level": "deg"}


def done_texts(kind: str, o: Offsets) -> list[str]:
    """What a finished calibration says: 100 %, done, and the offsets it found."""
    found = {"gyro": o.gyro, "accel": o.accel, "mag": o.mag,
             "level": tuple(degrees(a) for a in o.level)}[kind]  # fmt: skip
    return [
        progress_text(100),
        done(kind),
        f"{kind} offsets " + " ".join(f"{c:.4f}" for c in found) + f" {UNITS[kind]}",
    ]


def sample(run: Run, o: Offsets, s: tuple[float, ...] | None, armed: bool, gyro: Vec3,
           accel: Vec3, mag: Vec3, field_ned: Vec3, g: float
           ) -> tuple[Run | None, Offsets, list[tuple[bool, str]]]:  # fmt: skip
    """One raw reading (the state s it was taken at, the Earth's field NED [gauss]) into the run:
    the run (None: ended), the offsets (new once it ends) and what to say, each (a failure?,
    text). Armed or moving fails it; every 10 % is reported."""
    if s is None or armed or not at_rest(s):
        return None, o, [(True, failed("vehicle moved"))]
    field = rotate_to_body(field_ned, *euler_to_frd_ned(s[3], s[4], s[5]))
    run = add(run, gyro, accel, mag, field)
    said = []
    pct = progress(run)
    if pct >= run.reported + 10 and pct < 100:
        said.append((False, progress_text(pct)))
        run = run._replace(reported=pct)
    if run.n < SAMPLES:
        return run, o, said
    o = result(run, o, g)
    return None, o, said + [(False, text) for text in done_texts(run.kind, o)]
