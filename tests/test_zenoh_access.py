"""Who may command the vehicle over Zenoh (bridge.zsession.access_control): by default nobody
(cmd/* refused, telemetry open); with a users file, sessions log in and an operator commands
while a monitor only reads. Checked by what the vehicle did, with the real bridge, controller
and simulator, and Zenoh sessions on 127.0.0.1."""

from __future__ import annotations

import time

import pytest
import zenoh

from quadlink.bridge.params import ZenohConfig
from quadlink.bridge.zsession import access_control, open_session
from tests.test_bridge import get_json
from tests.vehicle_stack import Gcs, bridged_stack, free_tcp_port

ARM = "quadlink/vehicle0/cmd/arm"


def session(port: int, user: str = "", password_file: str = "") -> zenoh.Session:
    """A monitor's session to the bridge, logged in as `user` if given."""
    z = ZenohConfig(listen=(f"tcp/127.0.0.1:{port}",), user=user, password_file=password_file)
    return open_session(z, listens=False)


def replies(z: zenoh.Session, key: str, payload: bytes | None = None) -> list:
    return list(z.get(key, payload=payload, timeout=3.0))


def heard(z: zenoh.Session, key: str, wait_s: float = 2.0) -> int:
    got: list = []
    sub = z.declare_subscriber(key, lambda s: got.append(1))
    time.sleep(wait_s)
    sub.undeclare()
    return len(got)


def test_the_rules_say_who_may_command():
    assert access_control(ZenohConfig(commands="open")) is None  # today's open bridge
    default = access_control(ZenohConfig())
    assert default["default_permission"] == "deny"
    assert default["policies"] == [{"rules": ["all", "no_cmd"], "subjects": ["anyone"]}]
    users = access_control(ZenohConfig(users_file="u.txt", operators=("op",), monitors=("mon",)))
    roles = {s["id"]: s["usernames"] for s in users["subjects"]}
    assert roles == {"operators": ["op"], "monitors": ["mon"]}
    assert {"rules": ["all"], "subjects": ["operators"]} in users["policies"]


def test_by_default_nobody_commands_and_everybody_reads(tmp_path):
    port = free_tcp_port()
    gcs = Gcs()
    with bridged_stack(tmp_path, [gcs], f'[zenoh]\nlisten = ["tcp/127.0.0.1:{port}"]\n') as b:
        gcs.next("LOCAL_POSITION_NED")
        assert "cmd/* refused: no operator" in b.log.read_text()
        with session(port) as z:
            assert heard(z, "quadlink/vehicle0/mavlink/1/1/HEARTBEAT") >= 1
            t0 = time.monotonic()
            assert replies(z, ARM, b'{"arm": true}') == []  # refused: no reply, at once
            assert time.monotonic() - t0 < 2.0
            z.put(ARM, b'{"arm": true}')
            zid = str(z.info.zid())
        time.sleep(1.0)
        assert not gcs.next("HEARTBEAT").base_mode & 128  # still disarmed
        # The refusal is in the bridge's log, by the session's id (Zenoh's own account).
        refused = [ln for ln in b.log.read_text().splitlines() if "is unauthorized to" in ln]
        assert any(zid in ln and "(ingress) on quadlink/vehicle0/cmd" in ln for ln in refused), (
            zid, refused[:5])  # fmt: skip


def test_with_logins_an_operator_commands_and_a_monitor_only_reads(tmp_path):
    port = free_tcp_port()
    users = tmp_path / "users.txt"
    users.write_text("bridge:b-secret\noperator:op-secret\nmonitor:mon-secret\n")
    for name, pw in (("op", "op-secret"), ("mon", "mon-secret"), ("wrong", "guess")):
        (tmp_path / f"{name}.pw").write_text(pw + "\n")
    config = (f'[zenoh]\nlisten = ["tcp/127.0.0.1:{port}"]\nusers_file = "{users}"\n'
              'operators = ["operator"]\nmonitors = ["monitor"]\n')  # fmt: skip
    gcs = Gcs()
    with bridged_stack(tmp_path, [gcs], config) as b:
        gcs.next("LOCAL_POSITION_NED")
        assert "login required" in b.log.read_text()
        with session(port) as anon:  # no login: the bridge never admits it
            assert heard(anon, "quadlink/**") == 0
            assert replies(anon, ARM, b'{"arm": true}') == []
        with session(port, "operator", str(tmp_path / "wrong.pw")) as bad:
            assert heard(bad, "quadlink/**") == 0
            assert replies(bad, ARM, b'{"arm": true}') == []
        with session(port, "monitor", str(tmp_path / "mon.pw")) as mon:
            assert heard(mon, "quadlink/vehicle0/mavlink/1/1/HEARTBEAT") >= 1
            assert replies(mon, ARM, b'{"arm": true}') == []
        time.sleep(1.0)
        assert not gcs.next("HEARTBEAT").base_mode & 128
        with session(port, "operator", str(tmp_path / "op.pw")) as op:
            ok, res = get_json(op, ARM, b'{"arm": true}')
            assert ok and res["result"] == "ACCEPTED", res
        gcs.next("HEARTBEAT", 5.0, lambda m: m.base_mode & 128)  # armed, by the operator


def test_a_login_without_its_password_file_is_a_config_error():
    from quadlink.common.schema import ConfigError

    with pytest.raises(ConfigError, match="password_file"):
        session(1, "operator")
