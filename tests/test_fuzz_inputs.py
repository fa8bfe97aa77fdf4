"""Fuzzing the inputs tests/test_fuzz.py leaves: the simulator's HIL input, the controller's
HIL link, the mission file readers and the configuration loader (hypothesis). Frames are built
with a correct CRC (tests/test_fuzz.frame), weighted toward the messages each side reads, with
any payload bytes (NaN and inf included). The oracles: only the documented errors (none on a
link: bad input is counted, not raised; MissionFileError for a mission file, ConfigError for a
configuration); the simulated and controlled states stay finite; afterwards each still does its
job."""

from __future__ import annotations

import json
import math
import socket
import string
import tomllib
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from quadlink.common.faults import FaultLog
from quadlink.common.schema import ConfigError
from quadlink.config import Config, config_from_dict, config_to_toml
from quadlink.controller.flight import make_laws
from quadlink.controller.hil import GroundTruth, HilLink, SensorEstimate
from quadlink.controller.vehicle import VehicleLink, VehicleProcess
from quadlink.missions import MissionFileError, read_plan_lists, read_wpl
from quadlink.sitl.server import Flight, Session, TcpLink
from tests.test_fuzz import MESSAGES, QUIET, frame, listened

ROOT = Path(__file__).resolve().parents[1]
QUIET_LOCAL = [*QUIET, HealthCheck.filter_too_much]
HIL_TO_SIM = ("HIL_ACTUATOR_CONTROLS", "HEARTBEAT", "COMMAND_LONG")
SIM_TO_HIL = ("HIL_SENSOR", "HIL_GPS", "ODOMETRY", "HIL_STATE_QUATERNION", "HEARTBEAT",
              "COMMAND_ACK", "SYSTEM_TIME")  # fmt: skip
BY_NAME = {cls.name: (msgid, cls) for msgid, cls in MESSAGES}


def framed(names: tuple[str, ...]):
    """Frames of these messages (mostly) or of any, any payload, sometimes cut short."""

    @st.composite
    def one(draw) -> bytes:
        msgid, cls = (BY_NAME[draw(st.sampled_from(names))] if draw(st.integers(0, 4))
                      else draw(st.sampled_from(MESSAGES)))  # fmt: skip
        size = cls.unpacker.size
        payload = draw(st.binary(min_size=max(1, size // 2), max_size=min(255, size)))
        f = frame(msgid, cls, payload, draw(st.sampled_from([1, 255, 0])), 1,
                  draw(st.integers(0, 255)), False, b"")  # fmt: skip
        return f[: draw(st.integers(1, len(f)))] if not draw(st.integers(0, 9)) else f

    return st.lists(st.one_of(one(), st.binary(max_size=30)), min_size=1, max_size=6).map(b"".join)


def select_readable(sock: socket.socket) -> bool:
    import select

    return bool(select.select([sock], [], [], 0.0)[0])


def finite(values) -> bool:
    return all(math.isfinite(v) for v in values)


def no_inf(values) -> bool:
    """Finite or NaN (a mission item's "not set")."""
    return not any(math.isinf(v) for v in values)


# ------------------------------------------------------------------ the simulator's HIL input
@pytest.fixture(scope="module")
def session():
    """The simulator's session with an autopilot, over a real TCP connection on loopback."""
    srv = socket.create_server(("127.0.0.1", 0))
    b = socket.create_connection(srv.getsockname())
    a, _ = srv.accept()
    s = Session(TcpLink(a), Flight(), Config(), FaultLog(period_s=1e9), lambda: False)
    try:
        yield s
    finally:
        for x in (a, b, srv):
            x.close()


@settings(max_examples=300, deadline=None, suppress_health_check=QUIET_LOCAL)
@given(data=framed(HIL_TO_SIM))
def test_the_simulator_survives_any_autopilot_input_and_its_plant_stays_finite(session, data):
    session.parse(data)
    inbox, session.inbox = session.inbox, []
    for m in inbox:
        session.apply(m)
        assert all(0.0 <= u <= 1.0 for u in session.flight.u)  # clamped or refused
    session.step()  # a period under what was held
    assert finite(session.flight.s) and finite(session.flight.w)
    session.flight.s, session.flight.u = Flight().s, Flight().u  # each example from rest


# ------------------------------------------------------------------ the controller's HIL link
@pytest.fixture(scope="module", params=["odometry", "hil_state_quaternion", "estimator"])
def vehicle(request):
    """The vehicle on each state source (ground truth of either message, or its estimator),
    its HIL link (controller.hil.HilLink) connected to a socket the test writes to as the
    simulator."""
    gcs = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    gcs.bind(("127.0.0.1", 0))
    srv = socket.create_server(("127.0.0.1", 0))
    link = HilLink(*srv.getsockname(), sysid=1, connect_timeout_s=5.0)
    sim, _ = srv.accept()
    cfg = Config()
    laws = make_laws("hybrid-bl", cfg.nominal, cfg.gains, cfg.pid, cfg.rotor)
    vlink = VehicleLink(gcs.getsockname(), 1)
    home, dt = cfg.sitl.home, cfg.sim.control_dt_us
    source = (SensorEstimate(home, cfg.sitl.mag_field_ned_gauss, cfg.nominal.g, dt * 1e-6)
              if request.param == "estimator" else GroundTruth(request.param, home))  # fmt: skip
    vp = VehicleProcess(link, vlink, laws, "spiral", cfg, dt, home, source)
    said = listened(vp)
    try:
        yield vp, sim, said
    finally:
        for x in (vlink, link, sim, srv, gcs):
            x.close()


@settings(max_examples=300, deadline=None, suppress_health_check=QUIET_LOCAL)
@given(data=framed(SIM_TO_HIL))
def test_the_controller_survives_any_simulator_input(vehicle, data):
    """Sensors and states of any content, through the HIL link as they would come: the vehicle
    takes none that is not finite as its state, its commands stay in [0, 1], and nothing
    reports an internal error."""
    vp, sim, said = vehicle
    sim.sendall(data)
    msgs: list = []
    while vp.hil.pending(0.05):
        msgs += vp.hil.read()
    vp.on_hil(msgs)
    vp.telemetry()
    assert vp.s is None or finite(vp.s), vp.s
    assert all(0.0 <= u <= 1.0 for u in vp.last_u), vp.last_u
    assert not any("internal error" in t for t in said), said
    while select_readable(sim):  # the answers, read so that the socket never fills
        sim.recv(65536)


# ------------------------------------------------------------------ mission files
PLANS = sorted((ROOT / "missions").glob("*.plan"))
WPL = (ROOT / "missions" / "zigzag.waypoints").read_text()
SCALARS = st.none() | st.booleans() | st.integers() | st.floats() | st.text(max_size=8)
JSON = st.recursive(SCALARS, lambda inner: st.lists(inner, max_size=4)
                    | st.dictionaries(st.text(max_size=12), inner, max_size=5),
                    max_leaves=30)  # fmt: skip


def mutate(doc, draw, depth: int = 0):
    """doc with some of its values replaced by any JSON value, keys dropped or added."""
    if isinstance(doc, dict):
        out = {}
        for k, v in doc.items():
            r = draw(st.integers(0, 9))
            if r == 0:
                continue  # dropped
            out[k] = draw(JSON) if r == 1 else mutate(v, draw, depth + 1)
        if not draw(st.integers(0, 9)):
            out[draw(st.text(max_size=10))] = draw(JSON)
        return out
    if isinstance(doc, list):
        return [draw(JSON) if not draw(st.integers(0, 9)) else mutate(v, draw, depth + 1)
                for v in doc]  # fmt: skip
    return draw(JSON) if not draw(st.integers(0, 5)) else doc


@settings(max_examples=300, deadline=None, suppress_health_check=QUIET_LOCAL)
@given(st.data())
def test_a_mutated_plan_file_is_read_or_refused_with_a_mission_file_error(data):
    text = data.draw(st.sampled_from(PLANS)).read_text()
    doc = mutate(json.loads(text), data.draw)
    raw = json.dumps(doc)
    if data.draw(st.booleans()):  # or its bytes cut and spliced
        i = data.draw(st.integers(0, len(raw)))
        raw = raw[:i] + data.draw(st.text(max_size=5)) + raw[i + data.draw(st.integers(0, 5)) :]
    try:
        plan = read_plan_lists(raw)
    except MissionFileError:
        return
    for item in (*plan.mission, *plan.fence, *plan.rally):
        assert no_inf((item.param1, item.param2, item.param3, item.param4, item.z)), item


@settings(max_examples=300, deadline=None, suppress_health_check=QUIET_LOCAL)
@given(st.data())
def test_a_mutated_waypoint_file_is_read_or_refused_with_a_mission_file_error(data):
    lines = WPL.splitlines()
    for _ in range(data.draw(st.integers(1, 4))):
        i = data.draw(st.integers(0, len(lines) - 1))
        cols = lines[i].split("\t")
        j = data.draw(st.integers(0, len(cols) - 1))
        odd = ["nan", "inf", "-1", "1e400", "", "x", "999999"]
        cols[j] = data.draw(st.sampled_from(odd) | st.text(string.printable, max_size=6))
        lines[i] = "\t".join(cols)
    try:
        items = read_wpl("\n".join(lines))
    except MissionFileError:
        return
    for item in items:
        assert no_inf((item.param1, item.param2, item.param3, item.param4, item.z)), item


# ------------------------------------------------------------------ the configuration loader
DEFAULTS = tomllib.loads(config_to_toml(Config()))


@settings(max_examples=300, deadline=None, suppress_health_check=QUIET_LOCAL)
@given(st.data())
def test_a_mutated_configuration_loads_or_is_refused_with_a_config_error(data):
    doc = {section: dict(keys) for section, keys in DEFAULTS.items()}
    for _ in range(data.draw(st.integers(1, 5))):
        section = data.draw(st.sampled_from(sorted(doc)))
        if not data.draw(st.integers(0, 9)):
            doc[data.draw(st.text(max_size=8))] = {}  # an unknown table
            continue
        key = data.draw(st.sampled_from([*sorted(doc[section]), "typo_key"]))
        doc[section][key] = data.draw(
            st.none().map(lambda _: "") | st.booleans() | st.integers(-10**6, 10**6)
            | st.floats() | st.text(max_size=8) | st.lists(st.floats(), max_size=4))  # fmt: skip
    try:
        cfg = config_from_dict(doc)
    except ConfigError:
        return
    assert isinstance(cfg, Config)
