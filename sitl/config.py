"""[sim] and [sitl]: the loop rates and the simulator process's tables, and what the simulator
reads of the one configuration (quadlink.config.Config). Pure."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

from quadlink.common.frames import Home
from quadlink.common.schema import ConfigError, param
from quadlink.sitl.disturbances import DisturbanceConfig
from quadlink.sitl.params import Rotors, Table1
from quadlink.sitl.sensors import SensorNoise


@dataclass(frozen=True, slots=True)
class SimConfig:
    """Loop rates: RK4 physics and the controller's zero-order-hold period."""

    physics_rate_hz: float = param(1000.0, "Hz", lo=0.0, lo_open=True)
    control_rate_hz: float = param(250.0, "Hz", lo=0.0, lo_open=True)

    def check(self, where: str) -> None:
        """The control period must be a whole number of physics steps of whole microseconds."""
        n = self.physics_rate_hz / self.control_rate_hz
        if abs(n - round(n)) > 1e-9 or round(n) < 1:
            raise ConfigError(
                f"{where}.physics_rate_hz / control_rate_hz = {n:g}: must be a whole number >= 1"
            )
        if abs(1e6 / self.physics_rate_hz - round(1e6 / self.physics_rate_hz)) > 1e-6:
            raise ConfigError(f"{where}.physics_rate_hz: the step must be whole microseconds")

    @property
    def physics_dt_us(self) -> int:
        """Physics step [us]."""
        return round(1e6 / self.physics_rate_hz)

    @property
    def substeps(self) -> int:
        """Physics steps per control period."""
        return round(self.physics_rate_hz / self.control_rate_hz)

    @property
    def control_dt_us(self) -> int:
        """Control period [us]: a whole number of physics steps."""
        return self.physics_dt_us * self.substeps


@dataclass(frozen=True, slots=True)
class SitlConfig:
    """[sitl]: the simulator process (`quadlink sitl`), PX4's simulator MAVLink interface.

    Port 4560 + instance and system id 1 + instance, as PX4 SITL numbers its instances.
    state_interval_us: HIL_STATE_QUATERNION period, 0 = every step, -1 = off (a peer changes it
    with MAV_CMD_SET_MESSAGE_INTERVAL; PX4 asks for 5000 us).
    """

    instance: int = param(0, lo=0, hi=99)
    bind: str = param("127.0.0.1", doc="listen address (0.0.0.0 in containers)")
    port_base: int = param(4560, lo=0, hi=65435, doc="0: any free port (tests)")
    transport: str = param("tcp", choices=("tcp", "udp"), doc="udp: the first sender is the peer")
    udp_idle_s: float = param(5.0, "s", lo=0.0, lo_open=True, doc="a silent UDP peer is gone")
    udp_peer: str = param("", doc="host:port to send to first (PX4 -u); empty: first sender")
    lockstep: bool = param(True, doc="one plant step per HIL_ACTUATOR_CONTROLS")
    speed_factor: float = param(1.0, "x real time", lo=0.0, lo_open=True)
    actuator_timeout_s: float = param(0.5, "s", lo=0.0, lo_open=True, doc="real-time failsafe")
    lockstep_log_s: float = param(2.0, "s", lo=0.0, lo_open=True, doc="log a stalled wait")
    lockstep_timeout_s: float = param(0.0, "s", lo=0.0, doc="drop a stalled peer; 0 = never")
    spin_us: int = param(300, "us", lo=0, doc="poll for a lockstep answer before sleeping; 0 = no")
    on_reconnect: str = param("fresh", choices=("fresh", "resume"))
    initial: tuple[float, float, float, float] = param(
        (0.0, 0.0, 0.0, 0.0), "m, m, m, rad", doc="x, y, z, psi of a fresh flight"
    )
    gps_rate_hz: float = param(10.0, "Hz", lo=0.0, lo_open=True)
    state_interval_us: int = param(0, "us", lo=-1)
    home_lat_deg: float = param(47.397742, "deg", lo=-90.0, hi=90.0)  # PX4 SITL's home
    home_lon_deg: float = param(8.545594, "deg", lo=-180.0, hi=180.0)
    home_alt_m: float = param(488.0, "m")
    # The Earth's field at the default home (WMM: declination 3 deg, inclination 64 deg).
    mag_field_ned_gauss: tuple[float, float, float] = param((0.2097, 0.0110, 0.4300), "gauss")

    def check(self, where: str) -> None:
        """udp_peer is empty or host:port."""
        if self.udp_peer:
            host, _, port = self.udp_peer.rpartition(":")
            if not port.isdigit() or not 0 < int(port) < 65536:
                raise ConfigError(f"{where}.udp_peer = {self.udp_peer!r}: must be host:port")

    @property
    def port(self) -> int:
        """TCP port of this instance."""
        return self.port_base + self.instance

    @property
    def sysid(self) -> int:
        """MAVLink system id of this instance."""
        return 1 + self.instance

    @property
    def home(self) -> Home:
        """The geodetic origin of the local frame."""
        return Home(self.home_lat_deg, self.home_lon_deg, self.home_alt_m)


class SimulatorSettings(Protocol):
    """The tables the simulator process reads; quadlink.config.Config is one (read-only)."""

    plant: Table1
    rotor: Rotors
    sim: SimConfig
    disturbance: DisturbanceConfig
    sitl: SitlConfig
    sensor_noise: SensorNoise
