"""[bridge] and [zenoh]: the router's endpoints and the Zenoh session every process opens. Pure.

Ports follow PX4 SITL (DESIGN.md, ground stations): the controller's vehicle link arrives on UDP
14590 + instance; the bridge sends to 127.0.0.1:14550, where QGroundControl and MAVProxy listen,
and to 127.0.0.1:14540 + instance, where MAVSDK and offboard scripts listen. It never binds 14550.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

from quadlink.common.schema import ConfigError, param
from quadlink.common.signing import SecurityConfig

ENDPOINT_KINDS = ("udp", "udp-listen", "tcp-listen")


def parse_endpoint(text: str, where: str = "endpoint") -> tuple[str, str, int]:
    """'kind:host:port' as (kind, host, port): udp sends there (and answers whoever writes
    back), udp-listen and tcp-listen wait for clients that write or connect first."""
    parts = text.split(":")
    if len(parts) != 3 or parts[0] not in ENDPOINT_KINDS or not parts[1]:
        raise ConfigError(f"{where} = {text!r}: expected kind:host:port with kind one of "
                          f"{list(ENDPOINT_KINDS)}")  # fmt: skip
    try:
        port = int(parts[2])
    except ValueError:
        raise ConfigError(f"{where} = {text!r}: port {parts[2]!r} is not a number") from None
    if not 0 <= port <= 65535:
        raise ConfigError(f"{where} = {text!r}: port {port} out of 0-65535")
    return parts[0], parts[1], port


def parse_host_port(text: str, where: str) -> tuple[str, int]:
    """'host:port' as (host, port)."""
    _, host, port = parse_endpoint(f"udp:{text}", where)
    return host, port


@dataclass(frozen=True, slots=True)
class BridgeConfig:
    """[bridge]: `quadlink bridge`, the MAVLink router and Zenoh gateway."""

    vehicle_bind: str = param("127.0.0.1", doc="where the controller's link arrives (0.0.0.0 "
                              "in containers)")  # fmt: skip
    vehicle_port_base: int = param(14590, lo=0, hi=65435, doc="+ instance; 0: any free port")
    gcs: str = param("127.0.0.1:14550", doc="ground stations listen here; empty: none")
    offboard: str = param("127.0.0.1:14540", doc="+ instance: MAVSDK, offboard; empty: none")
    endpoints: tuple[str, ...] = param(
        (), strings=True, doc="more: udp:H:P, udp-listen:H:P, tcp-listen:H:P"
    )
    peer_timeout_s: float = param(10.0, "s", lo=0.0, lo_open=True,
                                  doc="forget a client silent this long")  # fmt: skip
    max_rx_rate: float = param(5000.0, "frames/s", lo=0.0, lo_open=True,
                               doc="from one client; beyond it frames are dropped")  # fmt: skip
    sysid: int = param(250, lo=1, hi=254, doc="the bridge's own MAVLink id (Zenoh commands)")
    vehicle: str = param("", doc="<vehicle> in the key expressions; empty: vehicle<instance>")
    zenoh: bool = param(True, doc="run the Zenoh gateway")

    def vehicle_key(self, instance: int) -> str:
        """<vehicle> in the key expressions of this instance."""
        return self.vehicle or f"vehicle{instance}"

    def check(self, where: str) -> None:
        for i, e in enumerate(self.endpoints):
            parse_endpoint(e, f"{where}.endpoints[{i}]")
        for name in ("gcs", "offboard"):
            if getattr(self, name):
                parse_host_port(getattr(self, name), f"{where}.{name}")
        if self.vehicle and not all(c.isalnum() or c in "-_" for c in self.vehicle):
            raise ConfigError(f"{where}.vehicle = {self.vehicle!r}: letters, digits, - and _")


@dataclass(frozen=True, slots=True)
class ZenohConfig:
    """[zenoh]: the Zenoh session of the bridge and the monitors. Locally the bridge is a peer
    listening on tcp/127.0.0.1:7447 and monitors connect to it (multicast scouting off); under
    docker compose everyone is a client of the router (connect = ["tcp/zenoh:7447"])."""

    mode: str = param("peer", choices=("peer", "client", "router"))
    listen: tuple[str, ...] = param(("tcp/127.0.0.1:7447",), strings=True,
                                    doc="the bridge listens here")  # fmt: skip
    connect: tuple[str, ...] = param((), strings=True,
                                     doc="everyone connects here; empty: monitors connect to "
                                     "listen")  # fmt: skip
    # Access (bridge.zsession.access_control): who may do what on the listening side.
    users_file: str = param(
        "", doc="the listening side's Zenoh user/password dictionary (user:password per "
        "line): sessions must log in as one of them"
    )  # fmt: skip
    operators: tuple[str, ...] = param(("operator",), strings=True,
                                       doc="users who may also use cmd/*")  # fmt: skip
    monitors: tuple[str, ...] = param(
        ("monitor",), strings=True, doc="users who may read (telemetry, records, plots)"
    )
    commands: str = param(
        "operator", choices=("operator", "open"), doc="operator: cmd/* only for operators "
        "(none without users_file, so cmd/* is refused); open: anyone who reaches the port may "
        "command the vehicle"
    )  # fmt: skip
    user: str = param("", doc="this session logs in as this user (users_file's)")
    password_file: str = param("", doc="a file holding this session's password")
    # TLS (tls/HOST:PORT endpoints in listen and connect): the listening side's certificate and
    # key, and the authority the connecting side checks it against (its name too).
    tls_certificate: str = param("", doc="PEM certificate the listening side presents")
    tls_private_key: str = param("", doc="PEM private key of tls_certificate")
    tls_root_ca: str = param("", doc="PEM certificate authority a connecting session trusts")


class VehicleInstance(Protocol):
    """What the bridge reads of [sitl]: the instance it serves and home's altitude."""

    instance: int
    home_alt_m: float


class BridgeSettings(Protocol):
    """The tables the bridge and the monitors read; quadlink.config.Config is one (read-only)."""

    bridge: BridgeConfig
    zenoh: ZenohConfig
    sitl: VehicleInstance
    security: SecurityConfig
