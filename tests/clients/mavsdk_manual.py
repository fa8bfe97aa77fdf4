"""A MAVSDK-Python 4 script that flies position mode with MAVSDK's ManualControl, as its
manual_control example does, run as its own process by tests/test_clients.py: sticks sent at
20 Hz from the start, take off, start_position_control, then centred sticks (hold), forward
stick (fly forward), centred again (stop), yaw stick (turn), throttle up (climb); then
start_altitude_control: forward stick (it tilts), centred (it levels and coasts); the sticks
stop (the vehicle holds). Prints one JSON line per step with what MAVSDK's telemetry saw;
exits 0 when every step passed, 1 otherwise."""

from __future__ import annotations

import math
import sys
import threading
import time

from mavsdk.plugins.action import Action
from mavsdk.plugins.manual_control import ManualControl
from mavsdk.plugins.telemetry import FlightMode, Telemetry
from steps import autopilot, say, wait  # tests/clients/steps.py, beside this script


def main(port: int) -> None:
    _sdk, system = autopilot(port)
    tel, action, manual = Telemetry(system), Action(system), ManualControl(system)
    wait("global position and home", lambda: (h := tel.health()) and h.is_global_position_ok
         and h.is_home_position_ok, 15.0)  # fmt: skip
    tel.set_rate_position_velocity_ned(20.0)
    sticks = [0.0, 0.0, 0.5, 0.0]  # x forward, y right, z throttle (0.5 centred), r yaw
    sending = threading.Event()
    sending.set()

    def send() -> None:
        while sending.is_set():
            manual.set_manual_control_input(*sticks)
            time.sleep(0.05)

    threading.Thread(target=send, daemon=True).start()
    action.arm()
    action.takeoff()
    wait("hold after take-off", lambda: tel.flight_mode() == FlightMode.HOLD
         and tel.position().relative_altitude_m > 2.3, 30.0)  # fmt: skip
    manual.start_position_control()
    wait("position mode", lambda: tel.flight_mode() == FlightMode.POSCTL, 5.0)

    def ned():
        pv = tel.position_velocity_ned()
        return pv.position, pv.velocity

    p0, _ = ned()
    time.sleep(1.0)
    p1, _ = ned()
    say("centred", drift_m=math.dist((p0.north_m, p0.east_m, p0.down_m),
                                     (p1.north_m, p1.east_m, p1.down_m)))  # fmt: skip

    sticks[0] = 0.55  # half the stick's travel past the deadzone: half of MPC_VEL_MANUAL
    wait("flying forward", lambda: math.hypot(ned()[1].north_m_s, ned()[1].east_m_s) > 4.8, 20.0)
    time.sleep(0.5)
    _, v = ned()
    course = math.degrees(math.atan2(v.east_m_s, v.north_m_s))
    off = (course - tel.heading().heading_deg + 180.0) % 360.0 - 180.0
    say("forward", speed=math.hypot(v.north_m_s, v.east_m_s), course_off_nose_deg=off,
        down=v.down_m_s)  # fmt: skip

    sticks[0] = 0.0
    wait("stopped", lambda: math.hypot(ned()[1].north_m_s, ned()[1].east_m_s) < 0.05, 30.0)
    p0, _ = ned()
    time.sleep(1.0)
    p1, _ = ned()
    say("stopped", drift_m=math.dist((p0.north_m, p0.east_m), (p1.north_m, p1.east_m)),
        mode=tel.flight_mode().name)  # fmt: skip

    sticks[3] = 0.55  # yaw right
    wait("turning", lambda: tel.attitude_angular_velocity_body().yaw_rad_s > 0.7, 10.0)
    time.sleep(0.5)
    rates = []
    for _ in range(60):  # 3 s: the yaw rate ripples with the hybrid-bl laws' switching
        rates.append(math.degrees(tel.attitude_angular_velocity_body().yaw_rad_s))
        time.sleep(0.05)
    sticks[3] = 0.0
    say("turned", yaw_rate_deg_s=sum(rates) / len(rates), low=min(rates), high=max(rates))

    sticks[2] = 1.0  # full throttle: climb at MPC_Z_VEL_MAX_UP
    wait("climbing", lambda: ned()[1].down_m_s < -2.9, 20.0)
    say("climb", up=-ned()[1].down_m_s)
    sticks[2] = 0.5
    wait("level", lambda: abs(ned()[1].down_m_s) < 0.05, 20.0)

    # Altitude mode: the stick tilts the vehicle, the throttle holds the height.
    manual.start_altitude_control()
    wait("altitude mode", lambda: tel.flight_mode() == FlightMode.ALTCTL, 5.0)
    down0 = ned()[0].down_m
    sticks[0] = 0.55  # half past the deadzone: half of MPC_MAN_TILT_MAX, nose down
    wait("pitched", lambda: tel.attitude_euler().pitch_deg < -15.0, 10.0)
    time.sleep(0.2)
    e, (p, v) = tel.attitude_euler(), ned()
    say("tilted", pitch=e.pitch_deg, roll=e.roll_deg, height_change=down0 - p.down_m,
        forward=math.hypot(v.north_m_s, v.east_m_s))  # fmt: skip
    sticks[0] = 0.0
    wait("levelled", lambda: abs(tel.attitude_euler().pitch_deg) < 1.0, 10.0)
    time.sleep(0.2)
    p, v = ned()
    say("coasting", speed=math.hypot(v.north_m_s, v.east_m_s), height_change=down0 - p.down_m,
        mode=tel.flight_mode().name)  # fmt: skip

    sending.clear()  # the sticks stop: the vehicle holds (AUTO.LOITER)
    wait("hold without sticks", lambda: tel.flight_mode() == FlightMode.HOLD, 5.0)
    say("sticks lost", mode=tel.flight_mode().name)
    action.land()
    wait("landed and disarmed", lambda: not tel.armed() and not tel.in_air(), 60.0)
    say("landed")


if __name__ == "__main__":
    main(int(sys.argv[1]))
