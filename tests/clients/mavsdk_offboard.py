"""A MAVSDK-Python 4 offboard script as MAVSDK's offboard examples write it, run as its own
process by tests/test_clients.py: take off, start offboard with a body-frame velocity and a yaw
rate, then a NED position with a heading, then a NED velocity, then an attitude with thrust,
body rates, and a global position; stop offboard (hold) and land.
Prints one JSON line per step with what MAVSDK's own telemetry saw; exits 0 when every step
passed, 1 with the failing step otherwise."""

from __future__ import annotations

import math
import sys
import time

from mavsdk.plugins.action import Action
from mavsdk.plugins.offboard import (
    Attitude,
    AttitudeRate,
    Offboard,
    PositionGlobalYaw,
    PositionNedYaw,
    VelocityBodyYawspeed,
    VelocityNedYaw,
)
from mavsdk.plugins.telemetry import FlightMode, Telemetry
from steps import autopilot, home_position, say, wait  # tests/clients/steps.py, beside it

# The collective thrust that holds the weight, over its maximum: m g / (4 kt omega_max^2) with
# the paper's Table 1 and omega_max 1000 rad/s (README, offboard).
HOVER_THRUST = 0.385
R_EARTH = 6378137.0  # m, as the vehicle's flat-earth frame


def main(port: int) -> None:
    _sdk, system = autopilot(port)
    tel, action, offboard = Telemetry(system), Action(system), Offboard(system)
    home = home_position(tel)
    tel.set_rate_position_velocity_ned(20.0)
    tel.set_rate_odometry(20.0)
    action.arm()
    action.takeoff()
    wait("in the air, holding", lambda: tel.position().relative_altitude_m > 2.3
         and tel.flight_mode() == FlightMode.HOLD, 30.0)  # fmt: skip

    def ned():
        pv = tel.position_velocity_ned()
        return pv.position, pv.velocity

    # Body frame: 1.5 m/s forward while turning at 20 deg/s: the velocity turns with the nose.
    offboard.set_velocity_body(VelocityBodyYawspeed(1.5, 0.0, 0.0, 20.0))
    offboard.start()
    wait("offboard", lambda: tel.flight_mode() == FlightMode.OFFBOARD, 5.0)
    time.sleep(3.0)
    # Rates from the vehicle's own ATTITUDE (the stack may run faster than real time, so not
    # from wall-clock differences); the course against the nose from ODOMETRY's body velocity,
    # one instant's (a heading and a velocity from two messages can be far apart in a turn).
    speeds, lags, rates = [], [], []
    t_end = time.monotonic() + 3.0
    while time.monotonic() < t_end:
        vb = tel.odometry().velocity_body
        lags.append(-math.degrees(math.atan2(vb.y_m_s, vb.x_m_s)))  # nose minus course
        speeds.append(math.hypot(vb.x_m_s, vb.y_m_s))
        rates.append(math.degrees(tel.attitude_angular_velocity_body().yaw_rad_s))
        time.sleep(0.05)
    say("body velocity", speed_min=min(speeds), speed_max=max(speeds), course_lag_deg_min=min(lags),
        course_lag_deg_max=max(lags), yaw_rate_deg_s=sum(rates) / len(rates))  # fmt: skip

    # NED position with a heading.
    offboard.set_position_ned(PositionNedYaw(5.0, -3.0, -4.0, 180.0))
    wait("at the position", lambda: math.dist((lambda p: (p.north_m, p.east_m, p.down_m))(
        ned()[0]), (5.0, -3.0, -4.0)) < 0.2, 40.0)  # fmt: skip
    wait("facing south", lambda: abs((tel.heading().heading_deg - 180.0 + 180.0) % 360.0
                                     - 180.0) < 2.0, 10.0)  # fmt: skip
    say("position", heading=tel.heading().heading_deg)

    # NED velocity: 1 m/s north.
    offboard.set_velocity_ned(VelocityNedYaw(1.0, 0.0, 0.0, 180.0))
    time.sleep(4.0)
    _, v = ned()
    e = tel.attitude_euler()
    say("ned velocity", north=v.north_m_s, east=v.east_m_s, down=v.down_m_s, roll=e.roll_deg,
        pitch=e.pitch_deg)  # fmt: skip

    # Attitude and thrust: rolled 10 deg right, facing east; the tilted thrust that holds the
    # weight. The position laws stand aside: the vehicle accelerates to its right (south).
    roll = 10.0
    offboard.set_attitude(Attitude(roll, 0.0, 90.0, HOVER_THRUST / math.cos(math.radians(roll))))

    def attitude_error() -> float:
        e = tel.attitude_euler()
        return max(abs(e.roll_deg - roll), abs(e.pitch_deg), abs(e.yaw_deg - 90.0))

    wait("the attitude", lambda: attitude_error() < 1.0, 10.0)
    e, (_, v) = tel.attitude_euler(), ned()
    say("attitude", roll=e.roll_deg, pitch=e.pitch_deg, yaw=e.yaw_deg, north=v.north_m_s,
        east=v.east_m_s)  # fmt: skip

    # Body rates: from level, turning left at 30 deg/s (rates, not angles: PX4 would hold a
    # roll it started with, as the vehicle does).
    roll = 0.0
    offboard.set_attitude(Attitude(0.0, 0.0, 90.0, HOVER_THRUST))
    wait("level", lambda: attitude_error() < 0.5, 10.0)
    offboard.set_attitude_rate(AttitudeRate(0.0, 0.0, -30.0, HOVER_THRUST))
    wait("turning", lambda: tel.attitude_angular_velocity_body().yaw_rad_s < -0.4, 10.0)
    rates, start = [], tel.heading().heading_deg
    deadline = time.monotonic() + 30.0
    while (start - tel.heading().heading_deg) % 360.0 < 90.0:  # a quarter turn
        if time.monotonic() > deadline:
            say("timeout", waiting_for="a quarter turn", rates=rates[-20:])
            sys.exit(1)
        rates.append(math.degrees(tel.attitude_angular_velocity_body().yaw_rad_s))
        time.sleep(0.02)
    say("attitude rate", yaw_rate_deg_s=sum(rates) / len(rates), roll=tel.attitude_euler().roll_deg)

    # A global position (SET_POSITION_TARGET_GLOBAL_INT): 6 m north of home, 4 m up.
    lat = home.latitude_deg + math.degrees(6.0 / R_EARTH)
    offboard.set_position_global(
        PositionGlobalYaw(
            lat, home.longitude_deg, 4.0, 0.0, PositionGlobalYaw.AltitudeType.REL_HOME
        )
    )

    def from_target() -> float:
        p = tel.position()
        dn = math.radians(p.latitude_deg - lat) * R_EARTH
        de = math.radians(p.longitude_deg - home.longitude_deg) * R_EARTH * math.cos(
            math.radians(lat))  # fmt: skip
        return math.hypot(dn, de, p.relative_altitude_m - 4.0)

    wait("at the global position", lambda: from_target() < 0.2, 60.0)
    say("global position", error_m=from_target(), heading=tel.heading().heading_deg)

    offboard.stop()
    wait("hold after offboard", lambda: tel.flight_mode() == FlightMode.HOLD, 5.0)
    action.land()
    wait("landed and disarmed", lambda: not tel.armed() and not tel.in_air(), 60.0)
    say("landed")


if __name__ == "__main__":
    main(int(sys.argv[1]))
