"""The vehicle's flight modes and what each flies: the pure core of the controller process.

Modes use PX4's encoding (DESIGN.md, ground stations): custom_mode = main << 16 | sub << 24, with
main 4 (AUTO) and sub 2 TAKEOFF, 3 LOITER (hold), 4 MISSION, 5 RTL, 6 LAND, and main 6
(OFFBOARD). AUTO.MISSION flies the uploaded mission (controller.mission); with none uploaded it
flies the scenario QL_SCENARIO names (the paper's fixed point, take-off staircase or spiral), so
a ground station starts a paper scenario with DO_SET_MODE (4, 4) or MISSION_START, with or
without a mission (a mission can also hold QL_SCENARIO items). Leaving AUTO.MISSION pauses the
mission; entering it again resumes the current item. Times are sim time [s]; positions in the
paper's frame [m].
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from math import atan2, cos, hypot, isfinite, pi, sin
from typing import NamedTuple

from quadlink.common import mavlink_enums as mav
from quadlink.common.flight_modes import (
    BY_PAIR,
    MAIN_ALTCTL,
    MAIN_AUTO,
    MAIN_OFFBOARD,
    MAIN_POSCTL,
    SUB_FOLLOW_TARGET,
    SUB_LAND,
    SUB_LOITER,
    SUB_MISSION,
    SUB_ORBIT,
    SUB_RTL,
    SUB_TAKEOFF,
    FlightMode,
)
from quadlink.common.frames import Home
from quadlink.controller import follow as fm
from quadlink.controller import geofence
from quadlink.controller import mission as ms
from quadlink.controller.params import VehicleConfig
from quadlink.controller.references import (
    Ref,
    Trajectory,
    fixed_point,
    orbit,
    stop,
    waypoints,
)
from quadlink.controller.shaping import (
    AttitudeSetpoint,
    Setpoint,
    altitude_sticks,
    manual_setpoint,
    shape,
    shape_attitude,
    yaw_step,
)

Point = tuple[float, float, float, float]  # x, y, z [m], psi [rad]
VC = VehicleConfig()  # PX4's speeds and distances the modes fly (controller.params_mav names them)

ARRIVED_M = 0.1  # a segment is done when the vehicle is this close to its end and slow


class Vehicle(NamedTuple):
    """Flight state of the vehicle (what the HEARTBEAT and EXTENDED_SYS_STATE report)."""

    armed: bool = False
    sub_mode: int = SUB_LOITER
    trajectory: Trajectory | None = None  # what the mode flies, from t_start
    t_start: float = 0.0
    target: tuple[float, float, float, float] | None = None  # where the mode ends (x, y, z, psi)
    landed: bool = True
    main_mode: int = MAIN_AUTO  # MAIN_OFFBOARD: tracking the ground station's setpoints
    # OFFBOARD's shaped reference, in the paper's frame: position, velocity, acceleration,
    # (psi, its rate and acceleration), jerk, and the slewed velocity the filter follows.
    offboard_ref: tuple[tuple[float, ...], ...] | None = None
    run: ms.Run | None = None  # the mission's progress (kept while paused)
    ground_since: float | None = None  # armed and landed since then [s]: the auto-disarm
    flown: bool = False  # in the air since it was armed: COM_DISARM_LAND, else _PRFLT applies
    # OFFBOARD with an attitude setpoint: the shaped attitude reference, (angle, rate,
    # acceleration) for phi, theta, psi; None otherwise.
    attitude_ref: tuple[tuple[float, float, float], ...] | None = None
    # DO_SET_ROI_LOCATION's point (x, y) [m]: the nose faces it in AUTO.MISSION and LOITER.
    roi: tuple[float, float] | None = None
    # The shaped heading (psi, rate, acceleration) that replaces the mode's own while it faces
    # the region of interest, or turns back from it; None: the mode's own heading.
    heading_ref: tuple[float, float, float] | None = None

    @property
    def pair(self) -> tuple[int, int]:
        """(main, sub) as PX4 reports the mode: the steered modes outside AUTO (OFFBOARD,
        POSCTL, ALTCTL), held in sub_mode LOITER so that nothing of an AUTO mode acts, without
        a sub mode."""
        if self.main_mode != MAIN_AUTO and self.sub_mode == SUB_LOITER:
            return (self.main_mode, 0)
        return (self.main_mode, self.sub_mode)

    @property
    def mode(self) -> FlightMode | None:
        """The mode's row in the table (quadlink.common.flight_modes)."""
        return BY_PAIR.get(self.pair)

    @property
    def steered(self) -> bool:
        """A ground station's setpoints, sticks or a followed target move the reference
        (offboard_ref): OFFBOARD, POSCTL, ALTCTL, AUTO.FOLLOW_TARGET (the table's steered)."""
        mode = BY_PAIR.get(self.pair)
        return mode is not None and mode.steered

    @property
    def custom_mode(self) -> int:
        """PX4's custom_mode of the current mode."""
        main, sub = self.pair
        return main << 16 | sub << 24

    @property
    def mode_name(self) -> str:
        """The mode's name, for STATUSTEXT."""
        mode = BY_PAIR.get(self.pair)
        return mode.name if mode is not None else str(self.sub_mode)


def reference(v: Vehicle, s: tuple[float, ...], t: float) -> Ref:
    """What the laws track now: the mode's trajectory, or holding where the vehicle is; facing
    the region of interest (face_roi) where one is set."""
    r = _mode_reference(v, s, t)
    if v.heading_ref is not None and not v.steered:
        return r._replace(psi=v.heading_ref)
    return r


def _mode_reference(v: Vehicle, s: tuple[float, ...], t: float) -> Ref:
    if v.steered and v.offboard_ref is not None:
        p, vel, acc, psi, jerk, _ = v.offboard_ref
        return Ref(*((p[i], vel[i], acc[i], jerk[i], 0.0) for i in range(3)),
                   tuple(psi))  # type: ignore[call-arg]  # fmt: skip
    if v.sub_mode == SUB_MISSION and v.run is not None:
        return ms.reference(v.run, t)
    if v.trajectory is None:
        return fixed_point(s[0], s[1], s[2], s[5]).r(0.0)
    return v.trajectory.r(t - v.t_start)


def _auto(v: Vehicle, sub_mode: int, **changes) -> Vehicle:
    """v in AUTO.<sub_mode>: every mode but OFFBOARD enters through here, so none leaves the
    offboard setpoints in charge (reference() follows them while main_mode is OFFBOARD)."""
    return v._replace(main_mode=MAIN_AUTO, sub_mode=sub_mode, offboard_ref=None,
                      attitude_ref=None, **changes)  # fmt: skip


def arm(v: Vehicle, s: tuple[float, ...], t: float = 0.0, vc: VehicleConfig = VC
        ) -> tuple[Vehicle, str | None]:  # fmt: skip
    """Arm at state s, the pre-arm checks passed (controller.commander.arming_refusal); in
    AUTO.TAKEOFF (commanded while disarmed) the climb starts. Returns the vehicle and the reason
    for a refusal (None when armed)."""
    if v.armed:
        return v, None
    if v.sub_mode == SUB_TAKEOFF and v.main_mode == MAIN_AUTO and v.target is not None:
        # A take-off commanded while disarmed (as QGroundControl does it) climbs once armed.
        return takeoff(v._replace(armed=True), s, t, v.target[2], vc)
    return _auto(v, SUB_LOITER, armed=True, trajectory=None, target=(s[0], s[1], s[2], s[5])), None


def disarm(v: Vehicle, force: bool) -> tuple[Vehicle, str | None]:
    """Disarm on the ground, or anywhere when forced (MAVLink's 21196 in param2)."""
    if not v.landed and not force:
        return v, "disarm refused: in the air (force with param2 = 21196)"
    return _auto(v, SUB_LOITER, armed=False, trajectory=None), None


def hold(v: Vehicle, s: tuple[float, ...], t: float) -> Vehicle:
    """Stop and hold: from what the laws track now, a stop to rest continuous through jerk
    (controller.references.stop; a fixed point where the vehicle is would step the reference's
    velocity to zero, which at the spiral's speed can flip it), then hold there."""
    brake, here = _stop_here(reference(v, s, t))
    return _auto(v, SUB_LOITER, t_start=t, target=here, trajectory=brake or fixed_point(*here))


def _after_stop(
    v: Vehicle,
    s: tuple[float, ...],
    t: float,
    plan: Callable[[Point], Trajectory],
) -> tuple[Trajectory, Point]:
    """What the laws track now brought to rest (references.stop, skipped when it is at rest),
    then plan(the point where it stopped); returns the whole and that point. A mode entered at
    speed (a return or a landing out of the spiral, a failsafe) starts without a step in the
    reference."""
    brake, here = _stop_here(reference(v, s, t))
    return _then(brake, plan(here)), here


def _stop_here(r0: Ref) -> tuple[Trajectory | None, Point]:
    """A stop from r0 (None when r0 is at rest) and the point where it ends."""
    if all(abs(a[i]) < 1e-6 for a in (r0.x, r0.y, r0.z) for i in (1, 2, 3)):
        return None, (r0.x[0], r0.y[0], r0.z[0], r0.psi[0])
    brake = stop(r0)
    e = brake.r(brake.end)
    return brake, (e.x[0], e.y[0], e.z[0], e.psi[0])


def _then(brake: Trajectory | None, then: Trajectory) -> Trajectory:
    """`brake`, then `then` from where it ends (just `then` without a brake)."""
    if brake is None:
        return then
    t_b = brake.end

    def r(u: float) -> Ref:
        return brake.r(u) if u < t_b else then.r(u - t_b)

    return Trajectory(then.name, r, tuple(t_b + j for j in then.jumps), t_b + then.end)


def position_control(v: Vehicle, s: tuple[float, ...], t: float) -> tuple[Vehicle, str | None]:
    """Enter POSCTL, PX4's position mode, from what the laws track at t: the sticks
    (manual_setpoint) then move the reference as offboard setpoints do (follow)."""
    entered, why = offboard(v, s, t)
    if why is not None:
        return v, why.replace("offboard", "position mode")
    return entered._replace(main_mode=MAIN_POSCTL), None


def altitude_control(v: Vehicle, s: tuple[float, ...], t: float) -> tuple[Vehicle, str | None]:
    """Enter ALTCTL, PX4's altitude mode: the sticks tilt the vehicle and set its climb rate
    (altitude_sticks), the attitude loop flies that; nothing holds the horizontal position."""
    entered, why = offboard(v, s, t)
    if why is not None:
        return v, why.replace("offboard", "altitude mode")
    return entered._replace(main_mode=MAIN_ALTCTL), None


def follow_target(v: Vehicle, s: tuple[float, ...], t: float) -> tuple[Vehicle, str | None]:
    """Enter AUTO.FOLLOW_TARGET from what the laws track at t: controller.follow's setpoints
    then move the reference as offboard setpoints do (follow)."""
    entered, why = offboard(v, s, t)
    if why is not None:
        return v, why.replace("offboard", "follow-me")
    return entered._replace(main_mode=MAIN_AUTO, sub_mode=SUB_FOLLOW_TARGET), None


def follow(v: Vehicle, sp: Setpoint, dt: float, vc: VehicleConfig = VC) -> Vehicle:
    """One control period dt [s] of a steered mode: its reference shaped towards the setpoint
    (controller.shaping.shape)."""
    if v.offboard_ref is None:
        return v
    return v._replace(offboard_ref=shape(v.offboard_ref, sp, dt, vc), attitude_ref=None)


def follow_attitude(v: Vehicle, sp: AttitudeSetpoint, s: tuple[float, ...], dt: float,
                    wn: float) -> Vehicle:  # fmt: skip
    """One control period dt [s] of an attitude setpoint, shaped (controller.shaping.
    shape_attitude); the steered reference follows the vehicle meanwhile (track_state)."""
    return track_state(v, s)._replace(attitude_ref=shape_attitude(v.attitude_ref, sp, s, dt, wn))


def track_state(v: Vehicle, s: tuple[float, ...]) -> Vehicle:
    """OFFBOARD's reference moved to the vehicle's state (position, velocity, heading and its
    rate; no acceleration): while an attitude setpoint flies the vehicle, a position setpoint
    or a mode that follows starts from where and how fast it is, without a step."""
    if v.offboard_ref is None:
        return v
    vel = (s[6], s[7], s[8])
    return v._replace(offboard_ref=((s[0], s[1], s[2]), vel, (0.0, 0.0, 0.0),
                                    (s[5], s[11], 0.0), (0.0, 0.0, 0.0), vel))  # fmt: skip


def offboard(v: Vehicle, s: tuple[float, ...], t: float | None = None
             ) -> tuple[Vehicle, str | None]:  # fmt: skip
    """Enter OFFBOARD from what the laws track at t (where the vehicle is when t is None):
    the setpoints, shaped by follow(), move the reference on from there without a step."""
    if not v.armed:
        return v, "offboard refused: disarmed"
    r = fixed_point(s[0], s[1], s[2], s[5]).r(0.0) if t is None else reference(v, s, t)
    ref = (*(tuple(a[k] for a in r[:3]) for k in range(3)), tuple(r.psi),
           tuple(a[3] for a in r[:3]), tuple(a[1] for a in r[:3]))  # fmt: skip
    # sub_mode LOITER: nothing of the mode left behind acts by itself (a landing's disarm).
    return v._replace(main_mode=MAIN_OFFBOARD, sub_mode=SUB_LOITER, trajectory=None,
                      offboard_ref=ref, target=None, attitude_ref=None), None  # fmt: skip


def reposition(v: Vehicle, s: tuple[float, ...], t: float,
               target: tuple[float, float, float, float], speed: float
               ) -> tuple[Vehicle, str | None]:  # fmt: skip
    """Fly to `target` (x, y, z, psi) at `speed` [m/s], then hold there (AUTO.LOITER)."""
    if not v.armed or v.landed:
        return v, "reposition refused: not flying"
    traj, _ = _after_stop(v, s, t, lambda here: waypoints([here, target], speed=speed))
    return _auto(v, SUB_LOITER, trajectory=traj, t_start=t, target=target), None


ROI_MODES = (SUB_MISSION, SUB_LOITER)  # PX4's navigator points the nose at an ROI in these
ROI_MIN_M = 1.0  # closer than this horizontally, the bearing to the ROI is not followed


def face_roi(v: Vehicle, s: tuple[float, ...], t: float, dt: float) -> Vehicle:
    """One control period dt [s] of the heading while a region of interest is set: in
    AUTO.MISSION and LOITER the nose turns to the bearing from the reference's position to the
    ROI (held while within ROI_MIN_M of it), shaped as offboard yaw is (_yaw_step: at most 45
    deg/s); in any other AUTO mode, or once the ROI is cleared, it turns back to the mode's own
    heading the same way, then the mode's heading takes over. OFFBOARD and position mode fly
    their own heading: the ROI waits."""
    if v.steered or (v.roi is None and v.heading_ref is None):
        # Every period runs this: no new Vehicle when there is nothing to change.
        return v if v.heading_ref is None else v._replace(heading_ref=None)
    base = _mode_reference(v, s, t)
    here = v.heading_ref or tuple(base.psi)
    if v.roi is not None and v.main_mode == MAIN_AUTO and v.sub_mode in ROI_MODES:
        dx, dy = v.roi[0] - base.x[0], v.roi[1] - base.y[0]
        goal = atan2(dy, dx) if hypot(dx, dy) > ROI_MIN_M else None
        return v._replace(heading_ref=yaw_step(here, goal, None, dt))  # type: ignore[arg-type]
    yaw = yaw_step(here, base.psi[0], None, dt)  # type: ignore[arg-type]
    off = atan2(sin(yaw[0] - base.psi[0]), cos(yaw[0] - base.psi[0]))
    if abs(off) < 1e-3 and abs(yaw[1] - base.psi[1]) < 1e-3:
        return v._replace(heading_ref=None)  # back on the mode's heading (modulo a turn)
    return v._replace(heading_ref=yaw)


ORBIT_ENTRY_SPEED = 2.0  # m/s, peak speed of the leg onto the circle
ORBIT_ACC = 4.0  # m/s^2: the tangential speed is capped so that v^2 / r stays below this


def orbit_circle(v: Vehicle, s: tuple[float, ...], t: float, centre: tuple[float, float],
                 radius: float, speed: float, z: float, yaw: str
                 ) -> tuple[Vehicle, str | None]:  # fmt: skip
    """Orbit `centre` (x, y) [m] at height z [m], radius [m], tangential speed [m/s] (> 0
    counter-clockwise seen from above, < 0 clockwise; capped to sqrt(ORBIT_ACC radius)), as
    PX4's orbit mode: from the braked reference, a leg to the nearest point of the circle, then
    the circle from rest (references.orbit). yaw: "centre" (front to it), "tangent" (front
    along the circle) or "hold" (keep the heading). Reported as POSCTL.ORBIT, as PX4 does."""
    if not v.armed or v.landed:
        return v, "orbit refused: not flying"
    if not (isfinite(radius) and 1.0 <= radius <= 1000.0 and isfinite(speed) and speed != 0.0):
        return v, f"orbit refused: radius {radius} m, speed {speed} m/s"
    cap = (ORBIT_ACC * radius) ** 0.5
    speed = max(-cap, min(cap, speed))
    brake, here = _stop_here(reference(v, s, t))
    dx, dy = here[0] - centre[0], here[1] - centre[1]
    theta0 = atan2(dy, dx) if hypot(dx, dy) > 1e-3 else here[3]
    side = 1.0 if speed > 0 else -1.0
    psi_entry = {"centre": theta0 + pi, "tangent": theta0 + side * pi / 2}.get(yaw, here[3])
    entry = (centre[0] + radius * cos(theta0), centre[1] + radius * sin(theta0), z, psi_entry)
    leg = waypoints([here, entry], speed=ORBIT_ENTRY_SPEED)
    psi0 = leg.r(leg.end).psi[0]  # the entry heading as the leg arrives at it (unwrapped)
    circle = orbit(centre, radius, speed, z, theta0, psi0, turn_yaw=yaw != "hold")
    traj = _then(_then(brake, leg), circle)
    return v._replace(main_mode=MAIN_POSCTL, sub_mode=SUB_ORBIT, trajectory=traj, t_start=t,
                      target=None, offboard_ref=None), None  # fmt: skip


def takeoff(v: Vehicle, s: tuple[float, ...], t: float, altitude: float, vc: VehicleConfig = VC
            ) -> tuple[Vehicle, str | None]:  # fmt: skip
    """Climb straight up to `altitude` [m] above the ground at MPC_TKO_SPEED, then hold.
    Disarmed, the vehicle enters AUTO.TAKEOFF and climbs once armed, as PX4 does."""
    if not (isfinite(altitude) and altitude > 0.0):
        return v, f"takeoff refused: altitude {altitude}"
    if not v.armed:
        return _auto(v, SUB_TAKEOFF, trajectory=None, target=(s[0], s[1], altitude, s[5])), None

    def up(p: Point) -> Point:
        return (p[0], p[1], altitude, p[3])

    traj, here = _after_stop(v, s, t, lambda p: waypoints([p, up(p)], speed=vc.takeoff_speed))
    return _auto(v, SUB_TAKEOFF, trajectory=traj, t_start=t, target=up(here)), None


def land(v: Vehicle, s: tuple[float, ...], t: float, vc: VehicleConfig = VC
         ) -> tuple[Vehicle, str | None]:  # fmt: skip
    """Descend straight down to the ground at MPC_LAND_SPEED; the vehicle disarms
    COM_DISARM_LAND after touchdown."""
    if not v.armed:
        return v, "land refused: disarmed"

    def down(p: Point) -> Point:
        return (p[0], p[1], -0.5, p[3])  # aim below the ground so touchdown is firm

    traj, here = _after_stop(v, s, t, lambda p: waypoints([p, down(p)], speed=vc.land_speed))
    return _auto(v, SUB_LAND, trajectory=traj, t_start=t, target=down(here)), None


def rtl_path(p: Point, vc: VehicleConfig = VC, dest: tuple[float, float] = (0.0, 0.0)
             ) -> Trajectory:  # fmt: skip
    """PX4's return from p: climb to RTL_RETURN_ALT if below it (at MPC_Z_VEL_MAX_UP), fly above
    dest (home, the origin, or a rally point) at MPC_XY_CRUISE, come down to RTL_DESCEND_ALT at
    MPC_Z_VEL_MAX_DN if above it, then land at MPC_LAND_SPEED."""
    x, y, z, psi = p
    z_ret = max(z, vc.rtl_return_alt_m)
    z_slow = min(z_ret, vc.rtl_descend_alt_m)
    dx, dy = dest
    legs = [
        ((x, y, z_ret, psi), vc.vel_max_up),
        ((dx, dy, z_ret, psi), vc.cruise_speed),
        ((dx, dy, z_slow, psi), vc.vel_max_down),
        ((dx, dy, -0.5, psi), vc.land_speed),
    ]
    pts, speeds = [p], []
    for q, speed in legs:  # no zero-length legs (each would hover a second)
        if hypot(q[0] - pts[-1][0], q[1] - pts[-1][1], q[2] - pts[-1][2]) > 1e-6:
            pts.append(q)
            speeds.append(speed)
    return waypoints(pts, speeds)


def return_to_launch(v: Vehicle, s: tuple[float, ...], t: float, vc: VehicleConfig = VC,
                     dest: tuple[float, float] = (0.0, 0.0)
                     ) -> tuple[Vehicle, str | None]:  # fmt: skip
    """Return to dest (home, or the rally point the vehicle picked) along rtl_path, from where
    what the laws track comes to rest; the vehicle disarms COM_DISARM_LAND after touchdown, as
    after LAND."""
    if not v.armed:
        return v, "return refused: disarmed"

    def back(p: Point) -> Trajectory:
        return rtl_path(p, vc, dest)

    traj, here = _after_stop(v, s, t, back)
    return _auto(v, SUB_RTL, trajectory=traj, t_start=t, target=(*dest, -0.5, here[3])), None


def mission(v: Vehicle, items: Sequence[ms.Item], home: Home, s: tuple[float, ...], t: float,
            scenario: Callable[[int], tuple[Trajectory, float]], default_scenario: int,
            first: int | None = None, vc: VehicleConfig = VC,
            safe_point: Callable[[Point], tuple[float, float]] = lambda p: (0.0, 0.0)
            ) -> tuple[Vehicle, list[ms.Event], str | None]:  # fmt: skip
    """Enter AUTO.MISSION: resume the paused mission, or start `items` at `first` (the
    scenario `default_scenario` when no mission is uploaded); its return items fly rtl_path to
    safe_point(where the return starts). Returns the vehicle, the mission events and the
    reason for a refusal."""
    if not v.armed:
        return v, [], "mission refused: disarmed"
    # Start where the laws' reference is, braked to rest first if it moves: no step in it.
    brake, here = _stop_here(reference(v, s, t))
    speeds = (vc.cruise_speed, vc.takeoff_speed, vc.land_speed)

    def rtl(p: Point) -> Trajectory:
        return rtl_path(p, vc, safe_point(p))

    if not items:
        stand_in = [ms.Item(ms.FRAME_MISSION, ms.QL_SCENARIO, param1=float(default_scenario))]
        run, events = ms.start(stand_in, home, here, t, 0, scenario, reports=False,
                               speeds=speeds, acceptance_m=vc.acceptance_radius_m)  # fmt: skip
    elif first is None and v.run is not None and v.run.items == tuple(items):
        run, events = ms.resume(v.run, here, t)
    else:
        if first is not None and not 0 <= first < len(items):
            return v, [], f"mission refused: no item {first}"
        run, events = ms.start(items, home, here, t, first or 0, scenario, speeds=speeds,
                               acceptance_m=vc.acceptance_radius_m, rtl=rtl)  # fmt: skip
    if run.leg is not None:
        run = run._replace(leg=_then(brake, run.leg))
    v = _auto(v, SUB_MISSION, trajectory=None, t_start=t, target=None, run=run)
    return v, events, None


def update(v: Vehicle, s: tuple[float, ...], t: float, vc: VehicleConfig = VC
           ) -> tuple[Vehicle, str | None, list[ms.Event]]:  # fmt: skip
    """What happens by itself: a finished take-off holds, a mission moves on, and a vehicle on
    the ground disarms: COM_DISARM_LAND [s] after a landing (< 0: never), COM_DISARM_PRFLT [s]
    after arming without a take-off (<= 0: never). Returns the vehicle, a message for the pilot
    when something changed, and the mission's events."""
    on_ground = ms.on_ground(s)
    flying_mission = v.sub_mode == SUB_MISSION and v.run is not None
    landed = on_ground and (
        not v.armed or v.sub_mode in (SUB_LAND, SUB_RTL, SUB_LOITER)
        or (flying_mission and ms.landing(v.run)))  # type: ignore[arg-type]  # fmt: skip
    # A mission's landing item counts from its end (its "landed" event, below), not touchdown.
    timing = landed and v.armed and not flying_mission
    since = (v.ground_since if v.ground_since is not None else t) if timing else None
    flown = v.armed and (v.flown or not landed)
    v = v._replace(landed=landed, ground_since=since, flown=flown)
    wait = vc.disarm_land_s if flown else vc.disarm_preflight_s
    if since is not None and (wait >= 0.0 if flown else wait > 0.0) and t - since >= wait:
        v = _auto(v, SUB_LOITER, armed=False, trajectory=None, target=None, ground_since=None,
                  flown=False)  # fmt: skip
        if flown:
            return v, "landed: disarmed", []
        return v, f"disarmed: no take-off within {wait:g} s of arming", []
    if flying_mission and v.armed:
        leg_end = v.run.target  # type: ignore[union-attr]
        run, events = ms.step(v.run, s, t)  # type: ignore[arg-type]
        v = v._replace(run=run)
        if any(e.kind == "landed" for e in events):
            # On the ground, held where the landing leg ended (below the ground: a firm
            # touchdown) until COM_DISARM_LAND disarms (above).
            aim = fixed_point(*(leg_end or (s[0], s[1], ms.GROUND_AIM_Z, s[5])))
            v = v._replace(sub_mode=SUB_LOITER, landed=True, target=None, trajectory=aim,
                           t_start=t)  # fmt: skip
            return v, "mission complete: landed", events
        if any(e.kind == "done" for e in events):
            return v, "mission complete", events
        return v, None, events
    if v.sub_mode == SUB_TAKEOFF and v.target is not None:
        x, y, z, _ = v.target
        if hypot(s[0] - x, s[1] - y, s[2] - z) < ARRIVED_M and abs(s[8]) < 0.2:
            # Hold where the take-off's reference ended: no step back to the vehicle's position.
            v = v._replace(sub_mode=SUB_LOITER, trajectory=fixed_point(*v.target), t_start=t)
            return v, "takeoff complete: holding", []
    return v, None, []


def landed_state(v: Vehicle) -> int:
    """MAV_LANDED_STATE for EXTENDED_SYS_STATE."""
    if v.landed:
        return mav.MAV_LANDED_STATE_ON_GROUND
    if v.sub_mode == SUB_TAKEOFF:
        return mav.MAV_LANDED_STATE_TAKEOFF
    if v.sub_mode in (SUB_LAND, SUB_RTL):
        return mav.MAV_LANDED_STATE_LANDING
    if v.sub_mode == SUB_MISSION and v.run is not None and v.run.phase != "done":
        if ms.landing(v.run):
            return mav.MAV_LANDED_STATE_LANDING
        if v.run.items[v.run.current].command == ms.NAV_TAKEOFF:
            return mav.MAV_LANDED_STATE_TAKEOFF
    return mav.MAV_LANDED_STATE_IN_AIR


def mission_state(v: Vehicle, count: int) -> tuple[int, int, int]:
    """MISSION_CURRENT's (seq, mission_state, mission_mode) for a mission of `count` items."""
    run = v.run if v.run is not None and v.run.reports else None
    in_mission = v.sub_mode == SUB_MISSION and v.main_mode == MAIN_AUTO
    mode = 1 if in_mission else 2  # MISSION_MODE: in mission mode, suspended
    if count == 0:
        return 0, mav.MISSION_STATE_NO_MISSION, mode
    if run is None:
        return 0, mav.MISSION_STATE_NOT_STARTED, mode
    if run.phase == "done":
        return run.current, mav.MISSION_STATE_COMPLETE, mode
    return run.current, (mav.MISSION_STATE_ACTIVE if in_mission else mav.MISSION_STATE_PAUSED), mode


class Inputs(NamedTuple):
    """What steers the steered modes this period (None: nothing has come)."""

    setpoint: Setpoint | AttitudeSetpoint | None = None  # offboard's
    manual: tuple[float, float, float, float] | None = None  # MANUAL_CONTROL's x, y, z, r
    target: fm.Target | None = None  # follow-me's (controller.follow)
    target_lost: bool = False  # the commander's verdict: no target for follow.LOST_S
    bearing: float | None = None  # follow-me's bearing from the target, period to period


class Steer(NamedTuple):
    """What a steered mode's input asks this period."""

    setpoint: Setpoint | AttitudeSetpoint | None
    climb_rate: float | None = None  # altitude mode: the thrust holds this climb rate [m/s]
    bearing: float | None = None


BRAKE = Setpoint(None, (0.0, 0.0, 0.0), None, None, 0.0)  # to a stop, heading held


def _sticks(v: Vehicle, i: Inputs, s: tuple[float, ...], t: float, dt: float,
            vc: VehicleConfig) -> Steer:  # fmt: skip
    """Position mode's sticks as a velocity setpoint; altitude mode's as an attitude and a
    climb rate (controller.shaping)."""
    assert i.manual is not None  # the commander holds when the sticks stop
    if v.main_mode == MAIN_ALTCTL:
        att, vz = altitude_sticks(*i.manual, vc)
        return Steer(att, vz, i.bearing)
    return Steer(manual_setpoint(*i.manual, s[5], vc), None, i.bearing)


def _target(v: Vehicle, i: Inputs, s: tuple[float, ...], t: float, dt: float,
            vc: VehicleConfig) -> Steer:  # fmt: skip
    """Follow-me: towards where controller.follow puts the vehicle, or, the target lost, to a
    stop where it is until one comes."""
    if i.target_lost or i.target is None:
        return Steer(BRAKE, None, i.bearing)
    bearing, sp = fm.step(i.target, i.bearing, s, t, dt, vc)
    return Steer(sp, None, bearing)


# What each kind of input (quadlink.common.flight_modes' input column) asks of its mode.
STEER: dict[str, Callable[..., Steer]] = {
    "sticks": _sticks,
    "setpoints": lambda v, i, s, t, dt, vc: Steer(i.setpoint, None, i.bearing),
    "target": _target,
}


class Period(NamedTuple):
    """One control period of the mode: what the laws fly."""

    v: Vehicle
    ref: Ref | None  # what the position laws track; None: the attitude loop flies `attitude`
    attitude: AttitudeSetpoint | None
    climb_rate: float | None  # with `attitude` in altitude mode [m/s]
    bearing: float | None  # follow-me's, for the next period


def clamp_steered(v: Vehicle, fence: geofence.Fence) -> Vehicle:
    """Setpoints and sticks move the reference only within the geofence: its position clamped
    (controller.geofence.clamp), and stopped where it was."""
    if v.offboard_ref is None:
        return v
    p, vel, acc, psi, jerk, slewed = v.offboard_ref
    clamped = geofence.clamp(fence, p)  # type: ignore[arg-type]
    if clamped != tuple(p):
        vel = acc = (0.0, 0.0, 0.0)
    return v._replace(offboard_ref=(clamped, vel, acc, psi, jerk, slewed))


def step(v: Vehicle, i: Inputs, s: tuple[float, ...], t: float, dt: float, vc: VehicleConfig,
         fence: geofence.Fence) -> Period:  # fmt: skip
    """One control period dt [s] at state s, time t [s]: a steered mode's input moves its
    reference (shaped, within the fence) or asks for an attitude; the nose faces a region of
    interest where one is set; the reference the laws track then."""
    mode = v.mode
    steer = (STEER[mode.input](v, i, s, t, dt, vc) if mode is not None and mode.input
             else Steer(None, None, i.bearing))  # fmt: skip
    if isinstance(steer.setpoint, AttitudeSetpoint):
        return Period(v, None, steer.setpoint, steer.climb_rate, steer.bearing)
    if steer.setpoint is not None:
        v = clamp_steered(follow(v, steer.setpoint, dt, vc), fence)
    v = face_roi(v, s, t, dt)
    return Period(v, reference(v, s, t), None, None, steer.bearing)
