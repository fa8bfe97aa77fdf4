"""A MAVSDK-Python 4 script as a new user writes it from MAVSDK's examples, run as its own
process by tests/test_clients.py: connect on udpin://0.0.0.0:PORT, set and read the take-off
altitude, arm, take off, go to a point with a heading, orbit a point, land. Prints one JSON line
per step with what the vehicle did (MAVSDK's own telemetry); exits 0 when every step passed, 1
with the failing step otherwise."""

from __future__ import annotations

import math
import sys
import time

from mavsdk.plugins.action import Action, OrbitYawBehavior
from mavsdk.plugins.telemetry import FixType, FlightMode, Telemetry
from steps import at_rest, autopilot, home_position, say, wait  # tests/clients/steps.py

R_EARTH = 6378137.0  # m, as the vehicle's flat-earth frame (WGS-84 equatorial radius)


def main(port: int) -> None:
    _sdk, system = autopilot(port)
    tel, action = Telemetry(system), Action(system)
    home = home_position(tel)
    say("connected", flight_mode=tel.flight_mode().name)

    # Telemetry a new user's script prints first: the GPS, whether it may arm, the IMU.
    gps = wait("a 3D fix", lambda: (g := tel.gps_info()) and g.fix_type == FixType.FIX_3D and g,
               10.0)  # fmt: skip
    wait("armable", lambda: tel.health().is_armable, 10.0)
    tel.set_rate_imu(50.0)
    imu = wait("IMU", lambda: (i := tel.imu()) and i.timestamp_us > 0 and i, 10.0)
    say("telemetry", satellites=gps.num_satellites, fix=gps.fix_type.name,
        accel_down=imu.acceleration_frd.down_m_s2)  # fmt: skip

    action.set_takeoff_altitude(3.0)
    say("takeoff altitude", value=action.get_takeoff_altitude())
    action.arm()
    wait("armed", tel.armed, 5.0)
    action.takeoff()
    wait("in air", tel.in_air, 10.0)
    wait("at take-off altitude", lambda: tel.position().relative_altitude_m > 2.9, 30.0)
    wait("hold after take-off", lambda: tel.flight_mode() == FlightMode.HOLD, 15.0)
    say("took off", rel_alt=tel.position().relative_altitude_m, mode=tel.flight_mode().name)

    north, east, up, yaw_deg = 6.0, 4.0, 5.0, 90.0  # 6 m north, 4 m east, 5 m up, facing east
    lat = home.latitude_deg + math.degrees(north / R_EARTH)
    lon = home.longitude_deg + math.degrees(east / (R_EARTH * math.cos(math.radians(
        home.latitude_deg))))  # fmt: skip
    action.goto_location(lat, lon, home.absolute_altitude_m + up, yaw_deg)

    def there() -> bool:
        p = tel.position()
        dn = math.radians(p.latitude_deg - lat) * R_EARTH
        de = math.radians(p.longitude_deg - lon) * R_EARTH * math.cos(math.radians(lat))
        return math.hypot(dn, de) < 0.3 and abs(p.relative_altitude_m - up) < 0.3

    wait("at the go-to point", there, 40.0)
    wait("facing east", lambda: abs(tel.heading().heading_deg - yaw_deg) < 3.0, 20.0)
    p = tel.position()
    say("went", rel_alt=p.relative_altitude_m, heading=tel.heading().heading_deg,
        mode=tel.flight_mode().name)  # fmt: skip

    # Orbit 3 m around a point 3 m east of where the vehicle is, at 2 m/s, facing the centre.
    radius, centre_lat = 3.0, lat
    centre_lon = lon + math.degrees(3.0 / (R_EARTH * math.cos(math.radians(lat))))
    action.do_orbit(radius, 2.0, OrbitYawBehavior.HOLD_FRONT_TO_CIRCLE_CENTER, centre_lat,
                    centre_lon, home.absolute_altitude_m + up)  # fmt: skip

    # The centre in the vehicle's local NED frame (home, the origin), and ODOMETRY: position
    # and attitude of one instant. The stack runs faster than real time, so a heading and a
    # position from two messages can be a large part of a turn apart.
    centre_n = math.radians(centre_lat - home.latitude_deg) * R_EARTH
    centre_e = math.radians(centre_lon - home.longitude_deg) * R_EARTH * math.cos(
        math.radians(home.latitude_deg))  # fmt: skip
    tel.set_rate_odometry(20.0)

    def polar() -> tuple[float, float, float]:
        """(distance to the centre, bearing from it, heading error to the centre) [m, rad, deg]"""
        o = tel.odometry()
        dn, de = o.position_body.x_m - centre_n, o.position_body.y_m - centre_e
        w, x, y, z = o.q.w, o.q.x, o.q.y, o.q.z
        heading = math.degrees(math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z)))
        to_centre = math.degrees(math.atan2(-de, -dn))  # heading towards the centre
        err = (heading - to_centre + 180.0) % 360.0 - 180.0
        return math.hypot(dn, de), math.atan2(dn, de), err

    wait("on the circle", lambda: abs(polar()[0] - radius) < 0.3 and tel.flight_mode()
         == FlightMode.POSCTL, 30.0)  # fmt: skip
    turned, worst_r, worst_yaw = 0.0, 0.0, 0.0
    last = polar()[1]
    deadline = time.monotonic() + 60.0
    while abs(turned) < 2.0 * math.pi and time.monotonic() < deadline:  # one whole turn
        time.sleep(0.05)
        d, bearing, err = polar()
        turned += math.remainder(bearing - last, 2.0 * math.pi)
        last = bearing
        if abs(turned) > 0.5:  # past the ramp-up
            worst_r, worst_yaw = max(worst_r, abs(d - radius)), max(worst_yaw, abs(err))
    say("orbited", turned_deg=math.degrees(turned), worst_radius_error_m=worst_r,
        worst_heading_error_deg=worst_yaw, mode=tel.flight_mode().name)  # fmt: skip

    action.land()
    wait("landed and disarmed", lambda: not tel.armed() and not tel.in_air(), 60.0)
    p = at_rest(tel)
    d, _, _ = polar()
    say("landed", rel_alt=p.relative_altitude_m, off_centre_m=d)


if __name__ == "__main__":
    main(int(sys.argv[1]))
