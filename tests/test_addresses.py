"""A peer configured by name ("bridge:14590", "host.docker.internal:14550", here "localhost")
is looked up once: each frame reaches it once, also after it has answered from its address,
and no datagram waits on a name lookup (under compose a query to Docker's DNS: measured p50
296 us a datagram by name against 9 us by address, on the controller's loop). Real UDP sockets
on 127.0.0.1."""

from __future__ import annotations

import socket

from pymavlink.dialects.v20 import common as mavlink2

from quadlink.bridge.params import BridgeConfig
from quadlink.bridge.router import Router
from quadlink.common.wire import dialect
from quadlink.controller.vehicle import VehicleLink


def udp_peer() -> socket.socket:
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind(("127.0.0.1", 0))
    s.settimeout(0.5)
    return s


def copies(sock: socket.socket) -> int:
    """Datagrams waiting on sock (the first within 0.5 s, then those already there)."""
    n = 0
    try:
        while True:
            sock.recv(65536)
            n, _ = n + 1, sock.settimeout(0.1)
    except TimeoutError:
        sock.settimeout(0.5)
        return n


def heartbeat() -> mavlink2.MAVLink_heartbeat_message:
    return mavlink2.MAVLink_heartbeat_message(6, 8, 0, 0, 4, 3)


def test_the_vehicle_sends_once_to_a_ground_station_given_by_name_that_answers():
    gcs = udp_peer()
    link = VehicleLink(("localhost", gcs.getsockname()[1]), 1)
    try:
        assert link.peers == [("127.0.0.1", gcs.getsockname()[1])]  # looked up once
        link.send(heartbeat())
        assert copies(gcs) == 1
        mav = mavlink2.MAVLink(None, srcSystem=255, srcComponent=190)
        gcs.sendto(heartbeat().pack(mav), ("127.0.0.1", link.sock.getsockname()[1]))
        link.recv()  # the answer, from the address the name stands for: no second peer
        link.send(heartbeat())
        assert copies(gcs) == 1 and len(link.peers) == 1
    finally:
        link.close()
        gcs.close()


def test_the_bridge_sends_once_to_a_ground_station_given_by_name_that_answers():
    gcs = udp_peer()
    cfg = BridgeConfig(vehicle_port_base=0, gcs=f"localhost:{gcs.getsockname()[1]}",
                       offboard="", endpoints=(), zenoh=False)  # fmt: skip
    router = Router(cfg)
    vehicle = udp_peer()
    mav = dialect.MAVLink(None, srcSystem=1, srcComponent=1)
    try:
        vehicle.sendto(heartbeat().pack(mav), router.address("vehicle"))
        router.poll(0.5)
        assert copies(gcs) == 1
        g = dialect.MAVLink(None, srcSystem=255, srcComponent=190)
        gcs.sendto(heartbeat().pack(g), router.endpoints[1].sock.getsockname())
        router.poll(0.5)  # the answer: the configured link's, not a new client's
        vehicle.sendto(heartbeat().pack(mav), router.address("vehicle"))
        router.poll(0.5)
        assert copies(gcs) == 1
        assert len(router.endpoints[1].links) == 1
    finally:
        vehicle.close()
        gcs.close()
