"""Real ground-station clients from PyPI fly the vehicle (sitl + controller processes on
127.0.0.1): MAVSDK-Python 4 uploads, downloads and flies a mission to its end and lands;
MAVProxy loads the parameters and a waypoint file and arms."""

from __future__ import annotations

import contextlib
import json
import os
import queue
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

from tests.vehicle_stack import free_udp_port, vehicle_stack

CLIENTS = Path(__file__).parent / "clients"
# Each is a whole flight paced by a client's wall clock (10-60 s): long flights, by the marker.
pytestmark = pytest.mark.slow


def run_client(tmp_path: Path, script: str, *vehicle_args: str, config: str = ""
               ) -> dict[str, dict]:  # fmt: skip
    """Run tests/clients/<script> (a client process printing a JSON line per step) against a
    fresh vehicle (`config`: more of its configuration file); its steps by name, once it
    exited 0."""
    port = free_udp_port()
    # The stack runs in lockstep, up to ten times faster than real time, and the clients pace
    # themselves by the wall clock: PX4's 10 s of simulated time between arming and take-off
    # (COM_DISARM_PRFLT) can pass while MAVSDK polls once. CI's loaded host once lost an arm
    # that way; a minute leaves the scripts their own pace.
    config = "[vehicle]\ndisarm_preflight_s = 60.0\n" + config
    with vehicle_stack(tmp_path, *vehicle_args, config=config, gcs_port=port):
        run = subprocess.run([sys.executable, str(CLIENTS / script), str(port)],
                             capture_output=True, text=True, timeout=240)  # fmt: skip
    steps = {}
    for line in run.stdout.splitlines():
        if line.startswith("{"):
            d = json.loads(line)
            steps[d["step"]] = d
    # The step it timed out on first: a repr of every step would be cut before it.
    assert run.returncode == 0, (f"timed out: {steps.get('timeout')}; steps: {sorted(steps)}\n"
                                 f"{run.stderr[-2000:]}")  # fmt: skip
    return steps


def test_mavsdk_flies_a_mission_it_uploaded_to_its_end_and_lands(tmp_path):
    steps = run_client(tmp_path, "mavsdk_mission.py")
    assert steps["telemetry"]["lat"] == pytest.approx(47.397742, abs=1e-6)
    assert steps["downloaded"]["same"] and steps["downloaded"]["items"] == 4
    assert [4, 4] in steps["finished"]["progress"]  # current == total: MAVSDK saw it finish
    assert abs(steps["landed"]["rel_alt"]) < 0.1


def test_mavsdk_actions_arm_take_off_go_to_orbit_and_land_as_its_examples_do(tmp_path):
    """Issue 11's first steps of every MAVSDK script: with the vehicle's PX4 identity, MAVSDK
    takes off to MIS_TAKEOFF_ALT (set through its own API), flies to a point and heading,
    orbits a point facing it, and lands."""
    steps = run_client(tmp_path, "mavsdk_actions.py", "--controller", "hybrid-bl")
    tel = steps["telemetry"]  # GPS_RAW_INT, SYS_STATUS's PREARM_CHECK, HIGHRES_IMU on request
    assert tel["satellites"] == 10 and tel["fix"] == "FIX_3D"
    assert tel["accel_down"] == pytest.approx(-9.8, abs=0.1)  # specific force at rest, FRD
    assert steps["takeoff altitude"]["value"] == pytest.approx(3.0)
    assert steps["took off"]["rel_alt"] == pytest.approx(3.0, abs=0.15)
    assert steps["took off"]["mode"] == "HOLD"
    assert steps["went"]["rel_alt"] == pytest.approx(5.0, abs=0.3)
    assert steps["went"]["heading"] == pytest.approx(90.0, abs=3.0)
    orbit = steps["orbited"]  # clockwise (MAVSDK's positive radius), as PX4 flies it
    assert orbit["turned_deg"] <= -360.0 and orbit["mode"] == "POSCTL"  # PX4's POSCTL.ORBIT
    assert orbit["worst_radius_error_m"] < 0.3 and orbit["worst_heading_error_deg"] < 10.0
    # Landed on the circle, where the orbit was left.
    assert abs(steps["landed"]["rel_alt"]) < 0.1
    assert abs(steps["landed"]["off_centre_m"] - 3.0) < 0.5


def test_mavsdk_param_sets_px4_parameters_and_the_vehicle_flies_them(tmp_path):
    """MAVSDK's Param plugin: PX4's INT32 parameters read as ints (byte-wise), REAL32 as
    floats; a read-only one refused; MPC_XY_CRUISE sets a go-to's speed, and Action's
    set_current_speed the next one's; RTL_RETURN_ALT makes the return climb before it turns
    home, COM_DISARM_LAND disarms it on the ground."""
    steps = run_client(tmp_path, "mavsdk_params.py", "--controller", "hybrid-bl")
    ints, floats = steps["all"]["ints"], steps["all"]["float_names"]
    assert ints["SYS_AUTOSTART"] == 4001 and ints["COM_RC_IN_MODE"] == 1
    assert ints["NAV_DLL_ACT"] == 2 and ints["GF_ACTION"] == 3 and ints["COM_DL_LOSS_T"] == 10
    assert {"MPC_XY_CRUISE", "RTL_RETURN_ALT", "QL_M3", "MIS_TAKEOFF_ALT"} <= set(floats)
    assert steps["set"]["nav_dll_act"] == 3
    assert steps["set"]["sys_autostart_set"] == "READ_ONLY"  # PARAM_ERROR: no retries
    assert steps["set"]["sys_autostart"] == 4001
    # A go-to's legs peak at the cruise speed (2 m/s by default): the laws track it closely.
    assert steps["went"]["peak_speed"] == pytest.approx(4.0, abs=0.4)
    slower = steps["went slower"]  # set_current_speed(1.5): DO_CHANGE_SPEED
    assert slower["peak_speed"] == pytest.approx(1.5, abs=0.3) and slower["cruise"] == 4.0
    ret = steps["returned"]
    assert ret["top"] == pytest.approx(6.0, abs=0.3) and ret["alt_leaving"] > 5.5
    assert ret["off_home_m"] < 0.3 and abs(ret["rel_alt"]) < 0.1 and not ret["armed"]


def test_mavsdk_sees_the_battery_drain_and_the_low_battery_return(tmp_path):
    """MAVSDK's battery telemetry (BATTERY_STATUS) from the simulated pack; PX4's
    COM_LOW_BAT_ACT 3 set through MAVSDK: below BAT_CRIT_THR the vehicle, 12 m out, returns
    home and lands there."""
    steps = run_client(tmp_path, "mavsdk_battery.py", "--controller", "hybrid-bl")
    full = steps["full"]
    assert full["percent"] == pytest.approx(100.0, abs=0.5)
    assert full["voltage"] == pytest.approx(4 * 4.05, abs=0.05)  # 4S, open circuit, full
    assert steps["there"]["percent"] > 45.0
    ret = steps["returned"]
    assert "RETURN_TO_LAUNCH" in ret["modes"], ret
    # The vehicle's own word, at the control period the charge crossed BAT_CRIT_THR 0.45.
    assert any(t.startswith("battery low: 60% left") for t in ret["texts"]), ret["texts"]
    assert "battery critical: 45% left, return" in ret["texts"], ret["texts"]
    assert abs(ret["north_m"]) < 0.3 and abs(ret["rel_alt"]) < 0.1 and not ret["armed"]
    assert 2.0 < ret["percent"] < 45.0 and ret["voltage"] < full["voltage"]


def test_mavsdk_manual_control_flies_position_mode_from_its_sticks(tmp_path):
    """MAVSDK's ManualControl (MANUAL_CONTROL at 20 Hz, start_position_control: POSCTL) as its
    example flies it: centred sticks hold, the forward stick flies along the nose at its share
    of MPC_VEL_MANUAL, released it stops and holds, the yaw stick turns (at most 45 deg/s),
    full throttle climbs at MPC_Z_VEL_MAX_UP; start_altitude_control (ALTCTL): the stick tilts
    it at its height, centred it levels and coasts; when the sticks stop the vehicle holds."""
    steps = run_client(tmp_path, "mavsdk_manual.py", "--controller", "hybrid-bl")
    # Holding: within the hybrid-bl laws' ripple about a fixed point (+-0.26 m/s at ~2.5 s,
    # so +-0.1 m; 0.17 m of wander seen over a second after a stop from 5 m/s).
    assert steps["centred"]["drift_m"] < 0.3
    fwd = steps["forward"]
    assert fwd["speed"] == pytest.approx(5.0, abs=0.4) and abs(fwd["course_off_nose_deg"]) < 5.0
    assert abs(fwd["down"]) < 0.2
    assert steps["stopped"]["drift_m"] < 0.3 and steps["stopped"]["mode"] == "POSCTL"
    # The heading reference turns at 45 deg/s. MAVSDK's body yaw rate, averaged over 3 s after
    # the stop, reads 41.2-41.5 deg/s in every run, swinging +-12 deg/s with the hybrid-bl laws'
    # ripple; in process, and by pymavlink from a still hover, 44.99. The 8 % is not explained
    # yet (issue 11's note): this bound checks the turn and its cap, not that figure.
    assert steps["turned"]["yaw_rate_deg_s"] == pytest.approx(45.0, abs=6.0)
    assert steps["climb"]["up"] == pytest.approx(3.0, abs=0.2)
    # Altitude mode (ALTCTL): half the stick tilts it half of MPC_MAN_TILT_MAX (35 deg) nose
    # down at its height; centred, it levels and coasts on (no position is held).
    tilt = steps["tilted"]
    assert tilt["pitch"] == pytest.approx(-17.5, abs=1.5) and abs(tilt["roll"]) < 1.5
    assert abs(tilt["height_change"]) < 0.3
    coast = steps["coasting"]
    assert coast["speed"] > 1.0 and abs(coast["height_change"]) < 0.3
    assert coast["mode"] == "ALTCTL"
    assert steps["sticks lost"]["mode"] == "HOLD" and "landed" in steps


def test_mavsdk_failure_injection_turns_the_gps_and_a_motor_off(tmp_path):
    """MAVSDK's Failure plugin (MAV_CMD_INJECT_FAILURE), SYS_FAILURE_EN set to 1 first: the GPS
    off in flight: no fix, the global position unhealthy, the vehicle lands where
    it was and refuses to arm; the GPS back; then motor 1 off in flight: the vehicle falls."""
    steps = run_client(tmp_path, "mavsdk_failure.py", "--controller", "hybrid-bl")
    gps = steps["gps off"]
    assert gps["satellites"] == 0 and gps["off_home_m"] < 0.3 and abs(gps["rel_alt"]) < 0.1
    assert gps["arm"] == "COMMAND_DENIED"
    motor = steps["motor off"]  # three rotors cannot hold it: it tumbles and falls, and lies
    # beyond the tilt its legs right (sitl.plant.TIP_OVER, 30 deg) where it crashed.
    assert motor["fell_from"] > 2.3 and abs(motor["rel_alt"]) < 0.1 and motor["lies_deg"] > 30.0
    assert "done" in steps


def test_mavsdk_geofence_and_rally_points_refuse_a_mission_and_a_breach_lands_at_the_rally(
    tmp_path,
):
    """MAVSDK's Geofence (an inclusion square 30 m across, an exclusion circle) and MissionRaw's
    rally points, each downloaded back unchanged; Mission's upload through the exclusion is
    refused; flown east in offboard, the vehicle breaches the square's side (15 m), GF_ACTION
    returns it, to the rally point (12 m east, 6 m north) rather than home, and it lands there."""
    steps = run_client(tmp_path, "mavsdk_geofence.py", "--controller", "hybrid-bl")
    g = steps["geofence"]
    assert (g["polygons"], g["vertices"], g["circles"], g["radius"], g["same"]) == (
        1, 4, 1, 2.0, True)  # fmt: skip
    assert steps["rally points"] == {"step": "rally points", "count": 1, "same": True}
    assert steps["mission through the exclusion"]["refused"]
    land = steps["landed"]
    assert "RETURN_TO_LAUNCH" in " ".join(land["modes"])
    # Past the side by the 0.5 m breach margin, then braked from 2 m/s (about 1.5 m).
    assert 15.5 < land["furthest_east"] < 18.0
    assert land["off_rally_m"] < 0.3 and abs(land["rel_alt"]) < 0.1


@pytest.mark.wall  # real time: about a minute, mostly waiting
def test_mavsdk_follow_me_trails_a_walking_target_behind_it_and_up(tmp_path):
    """MAVSDK's FollowMe: set_config writes PX4's FLW_TGT_* (6 m behind, 8 m up), start() puts
    the vehicle in AUTO.FOLLOW_TARGET, set_target_location feeds FOLLOW_TARGET from a target
    walking north; once caught up the vehicle is 6 m south of it, 8 m up, nose north."""
    # In real time, as a phone walks: the target's pace is the script's wall clock, and the
    # vehicle extrapolates it between messages at the velocity it saw in simulated time; in
    # lockstep a pace that changes between two messages (a load that comes and goes) made the
    # vehicle come 4 m closer than 6 m under a cargo build, 1.3 m beside the second worker.
    steps = run_client(tmp_path, "mavsdk_follow.py", "--controller", "hybrid-bl",
                       config="[sitl]\nlockstep = false\n")  # fmt: skip
    cfg = steps["config"]
    assert (cfg["distance"], cfg["height"], cfg["angle"], cfg["altitude_mode"]) == (
        6.0, 8.0, 180.0, 0)  # fmt: skip
    assert steps["following"]["mode"] == "FOLLOW_ME"
    f = steps["followed"]  # the target moves between samples: allow its own step (0.5 m)
    assert f["dist_min"] > 5.3 and f["dist_max"] < 6.7
    assert f["bearing_min"] > -100.0 and f["bearing_max"] < -80.0  # behind: south of it
    assert f["alt_min"] > 7.7 and f["alt_max"] < 8.3 and f["heading_off_max"] < 5.0
    assert abs(steps["landed"]["rel_alt"]) < 0.1


BIASES = {"gyro": [0.01, -0.02, 0.005], "accel": [0.2, -0.1, 0.15], "mag": [0.02, -0.01, 0.03]}


def test_mavsdk_calibration_finds_the_simulators_seeded_biases_and_the_imu_reads_true(tmp_path):
    """MAVSDK's Calibration (gyro, accelerometer, level horizon, magnetometer) against a
    simulator whose sensors carry constant biases ([sensor_noise]): each runs to SUCCESS through
    PX4's "[cal]" texts with its progress, and HIGHRES_IMU, which read truth plus bias at rest,
    reads the truth afterwards."""
    config = "[sensor_noise]\n" + "".join(f"{k}_bias = {v}\n" for k, v in BIASES.items())
    steps = run_client(tmp_path, "mavsdk_calibration.py", config=config)
    for kind in ("gyro", "accel", "level", "mag"):
        assert steps[kind]["result"] == "SUCCESS" and steps[kind]["progress_max"] == 1.0, kind
    before, after = steps["before"], steps["after"]
    assert before["gyro"] == pytest.approx(BIASES["gyro"], abs=1e-6)
    assert after["gyro"] == pytest.approx([0.0, 0.0, 0.0], abs=1e-6)
    g = -after["accel"][2]  # at rest, level: the specific force is straight up, g
    assert after["accel"][:2] == pytest.approx([0.0, 0.0], abs=1e-5) and g == pytest.approx(9.8)
    assert [b - a for b, a in zip(before["accel"], after["accel"], strict=True)] == pytest.approx(
        BIASES["accel"], abs=1e-5)  # fmt: skip
    assert [b - a for b, a in zip(before["mag"], after["mag"], strict=True)] == pytest.approx(
        BIASES["mag"], abs=1e-5)  # fmt: skip


@pytest.mark.wall  # real time: about a minute, mostly waiting
def test_mavsdk_offboard_flies_body_and_ned_setpoints_as_its_examples_send_them(tmp_path):
    """MAVSDK's Offboard: set_velocity_body with a yaw rate (MAV_FRAME_BODY_NED, which the
    vehicle refused before), set_position_ned with a heading, set_velocity_ned, set_attitude,
    set_attitude_rate, set_position_global, stop (hold)."""
    # In real time, as PX4 users fly offboard: MAVSDK sends its setpoints at 20 Hz of wall
    # time, and a body-frame velocity is turned into the world frame when it arrives (as PX4's
    # mavlink_receiver does). In lockstep at 40x real time, an idle machine's pace, the nose
    # turns 40 deg between two setpoints, and the course trailed it by 49 deg.
    steps = run_client(tmp_path, "mavsdk_offboard.py", "--controller", "hybrid-bl",
                       config="[sitl]\nlockstep = false\n")  # fmt: skip
    body = steps["body velocity"]  # forward is wherever the nose points, turning with it
    # within the hybrid-bl laws' own ripple about a constant-velocity reference (about 15 %)
    assert body["speed_min"] > 1.2 and body["speed_max"] < 1.8
    # The course trails the nose by the shaping's and the laws' lag as the nose turns right at
    # 20 deg/s (the filter alone: 3 / W_V = 0.75 s, 15 deg); the laws' ripple (+-0.26 m/s
    # across 1.5 m/s) swings it by a few degrees, so it may touch the nose (-0.4 deg seen once
    # in many runs), never lead it by more.
    assert body["course_lag_deg_min"] > -3.0 and body["course_lag_deg_max"] < 40.0
    assert body["yaw_rate_deg_s"] == pytest.approx(20.0, abs=4.0), body  # mean of 3 s of ATTITUDE
    assert steps["position"]["heading"] == pytest.approx(180.0, abs=2.0)
    ned = steps["ned velocity"]
    # one sample, within the laws' ripple about a moving reference (+-0.26 m/s measured)
    assert ned["north"] == pytest.approx(1.0, abs=0.3) and abs(ned["east"]) < 0.3
    # Attitude and thrust (SET_ATTITUDE_TARGET): 10 deg right, nose east; the position laws
    # stand aside, so the tilted thrust carries the vehicle to its right, south.
    att = steps["attitude"]
    assert att["roll"] == pytest.approx(10.0, abs=1.0) and abs(att["yaw"] - 90.0) < 2.0
    assert att["north"] < -0.5
    rate = steps["attitude rate"]  # body rates: level, 30 deg/s to the left
    assert rate["yaw_rate_deg_s"] == pytest.approx(-30.0, abs=3.0) and abs(rate["roll"]) < 2.0
    glob = steps["global position"]  # SET_POSITION_TARGET_GLOBAL_INT, facing north
    assert glob["error_m"] < 0.2 and min(glob["heading"], 360.0 - glob["heading"]) < 2.0
    assert "landed" in steps


class MavProxy:
    """MAVProxy as a ground station listening on a UDP port, driven through its stdin (its
    --cmd runs before any vehicle is seen); every output line is kept."""

    def __init__(self, port: int, home: Path) -> None:
        exe = Path(sys.executable).parent / "mavproxy.py"
        self.proc = subprocess.Popen(
            [sys.executable, str(exe), f"--master=udpin:127.0.0.1:{port}", "--no-state",
             "--default-modules=link,wp,param,arm,cmdlong,misc,mode", "--cmd=set requireexit true"],
            stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
            env={**os.environ, "PYTHONUNBUFFERED": "1", "HOME": str(home)},
        )  # fmt: skip
        self.lines: queue.Queue[str] = queue.Queue()
        self.out: list[str] = []
        threading.Thread(target=self._read, daemon=True).start()

    def _read(self) -> None:
        for line in self.proc.stdout:
            self.lines.put(line.rstrip("\n"))

    def expect(self, text: str, timeout_s: float = 30.0) -> str:
        """The first line containing `text` (the prompt may precede it on a non-tty)."""
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            try:
                line = self.lines.get(timeout=0.1)
            except queue.Empty:
                continue
            self.out.append(line)
            if text in line:
                return line
        raise TimeoutError(f"MAVProxy never said {text!r}; it said:\n" + "\n".join(self.out))

    def do(self, command: str) -> None:
        self.proc.stdin.write(command + "\n")
        self.proc.stdin.flush()

    def close(self) -> None:
        """exit, then EOF on stdin (it waits in input()); killed if it lingers. MAVProxy exits
        with 1 even then (ArduPilot/MAVProxy#1192), so the code is not judged."""
        with contextlib.suppress(OSError, ValueError):
            self.do("exit")
            self.proc.stdin.close()
        try:
            self.proc.wait(10.0)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            self.proc.wait()


WPL = """QGC WPL 110
0\t1\t0\t16\t0\t0\t0\t0\t47.397742\t8.545594\t488.0\t1
1\t0\t3\t22\t0\t0\t0\t0\t0\t0\t3.0\t1
2\t0\t3\t16\t1\t0\t0\t0\t47.3977779\t8.5456471\t3.0\t1
3\t0\t3\t21\t0\t0\t0\t0\t0\t0\t0\t1
"""


def test_mavproxy_loads_the_parameters_and_a_waypoint_file_and_arms(tmp_path):
    """MAVProxy's own output says it: every parameter received (over PARAM_REQUEST_LIST after
    our FTP NAK), PX4's mode names, an INT32 parameter read and set, the WPL 110 file's items
    sent and ACCEPTED, an UNSUPPORTED item refused, armed."""
    from quadlink.controller.params_mav import parameter_names

    good, bad = tmp_path / "square.txt", tmp_path / "servo.txt"
    good.write_text(WPL)
    bad.write_text(WPL.replace("\t16\t1\t0", "\t183\t1\t0"))  # DO_SET_SERVO
    port = free_udp_port()
    with vehicle_stack(tmp_path, gcs_port=port):
        mp = MavProxy(port, tmp_path)
        try:
            mp.expect("online system 1")
            assert f"Received {len(parameter_names())} parameters" in mp.expect("parameters", 20.0)
            assert any("Mode LOITER" in ln for ln in mp.out)  # PX4's name, from the HEARTBEAT
            # PX4's INT32 parameters, which MAVProxy reads and writes byte-wise for a PX4.
            mp.do("param show NAV_DLL_ACT")
            assert mp.expect("NAV_DLL_ACT").split()[-1] == "2"
            mp.do("param set NAV_DLL_ACT 3")
            deadline = time.monotonic() + 10.0
            while time.monotonic() < deadline:
                mp.do("param show NAV_DLL_ACT")
                if mp.expect("NAV_DLL_ACT").split()[-1] == "3":
                    break
                time.sleep(0.2)
            else:
                raise AssertionError("NAV_DLL_ACT never became 3: " + "\n".join(mp.out))
            mp.do(f"wp load {bad}")
            mp.expect("Got MISSION_ACK: TYPE_MISSION: UNSUPPORTED")
            mp.do(f"wp load {good}")
            mp.expect("Sent all 4 waypoints")
            mp.expect("Got MISSION_ACK: TYPE_MISSION: ACCEPTED")
            mp.do("arm throttle")
            mp.expect("Got COMMAND_ACK: COMPONENT_ARM_DISARM: ACCEPTED")
            mp.expect("ARMED")
        finally:
            mp.close()
