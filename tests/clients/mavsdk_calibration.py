"""A MAVSDK-Python 4 calibration script, run as its own process by tests/test_clients.py: read
the IMU at rest, calibrate the gyro, the accelerometer, the level horizon and the magnetometer
with the Calibration plugin (it follows PX4's "[cal]" STATUSTEXTs), and read the IMU again.
Prints one JSON line per step with what MAVSDK's own telemetry saw; exits 0 when every step
passed, 1 with the failing step otherwise."""

from __future__ import annotations

import sys
import threading
import time

from mavsdk.plugins.calibration import Calibration, CalibrationResult
from mavsdk.plugins.telemetry import Telemetry
from steps import autopilot, home_position, say, wait  # tests/clients/steps.py, beside it


def imu_mean(tel: Telemetry, seconds: float = 1.0) -> dict[str, list[float]]:
    """HIGHRES_IMU's readings averaged over a second of the script's clock."""
    rows = []
    t_end = time.monotonic() + seconds
    while time.monotonic() < t_end:
        i = tel.imu()
        a, w, m = i.acceleration_frd, i.angular_velocity_frd, i.magnetic_field_frd
        rows.append((a.forward_m_s2, a.right_m_s2, a.down_m_s2, w.forward_rad_s, w.right_rad_s,
                     w.down_rad_s, m.forward_gauss, m.right_gauss, m.down_gauss))  # fmt: skip
        time.sleep(0.02)
    mean = [sum(c) / len(rows) for c in zip(*rows, strict=True)]
    return {"accel": mean[0:3], "gyro": mean[3:6], "mag": mean[6:9]}


def calibrate(start, what: str) -> None:
    """Run one calibration to its end, as MAVSDK's calibrate example does: progress until
    SUCCESS (or a failure)."""
    ended, seen = threading.Event(), []

    def on(result, data, _user) -> None:
        seen.append((result.name, round(data.progress, 2) if data.has_progress else None))
        if result != CalibrationResult.NEXT:
            ended.set()

    start(on)
    if not ended.wait(60.0):
        say("timeout", waiting_for=f"{what} calibration", seen=seen)
        sys.exit(1)
    progress = [p for _, p in seen if p is not None]
    say(what, result=seen[-1][0], progress_max=max(progress, default=None),
        updates=len(seen))  # fmt: skip
    if seen[-1][0] != "SUCCESS":
        sys.exit(1)


def main(port: int) -> None:
    _sdk, system = autopilot(port)
    tel, cal = Telemetry(system), Calibration(system)
    home_position(tel)
    tel.set_rate_imu(50.0)
    wait("IMU", lambda: tel.imu().timestamp_us > 0, 10.0)
    say("before", **imu_mean(tel))
    calibrate(cal.calibrate_gyro_async, "gyro")
    calibrate(cal.calibrate_accelerometer_async, "accel")
    calibrate(cal.calibrate_level_horizon_async, "level")
    calibrate(cal.calibrate_magnetometer_async, "mag")
    time.sleep(0.5)
    say("after", **imu_mean(tel))


if __name__ == "__main__":
    main(int(sys.argv[1]))
