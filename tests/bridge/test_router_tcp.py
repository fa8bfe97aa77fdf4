"""The router's TCP endpoint against a client that stops reading: real sockets on 127.0.0.1,
the router in this process so its counters can be read."""

from __future__ import annotations

import select
import socket
import time

from quadlink.bridge.params import BridgeConfig
from quadlink.bridge.router import TCP_QUEUE_BYTES, Router
from quadlink.common.wire import dialect, is_bad, receiver


def _frames(n: int, start: int) -> list[bytes]:
    """n ENCAPSULATED_DATA frames (265 bytes each: no MAVLink 2 truncation), numbered."""
    mav = dialect.MAVLink(None, srcSystem=1, srcComponent=1)
    mav.robust_parsing = True
    data = bytes(range(1, 254))
    return [mav.encapsulated_data_encode((start + i) % 65536, data).pack(mav) for i in range(n)]


def test_a_tcp_client_that_stops_reading_gets_whole_frames_and_the_others_keep_theirs():
    gcs = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    gcs.bind(("127.0.0.1", 0))
    gcs.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 24)
    cfg = BridgeConfig(vehicle_port_base=0, gcs=f"127.0.0.1:{gcs.getsockname()[1]}",
                       offboard="", endpoints=("tcp-listen:127.0.0.1:0",), zenoh=False)  # fmt: skip
    router = Router(cfg)
    vehicle = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    client = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
    client.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4096)  # a slow reader's small window
    try:
        client.connect(router.address("ep0"))
        while not router.endpoints[-1].links:
            router.poll(0.1)
        link = next(iter(router.endpoints[-1].links.values()))
        # 12 MB from the vehicle, well beyond what the kernel and the queue hold for a client
        # that reads nothing; the router is served between bursts, as its loop would be.
        sent = got_by_gcs = 0
        for _ in range(450):
            for f in _frames(100, sent):
                vehicle.sendto(f, router.address("vehicle"))
            sent += 100
            while select.select([router.vehicle.sock], [], [], 0.0)[0]:
                router.poll(0.0)
            got_by_gcs += _drain_udp(gcs, 0.0)
        got_by_gcs += _drain_udp(gcs, 0.2)
        arrived = router.stats()
        vehicle_rx = next(v["rx_frames"] for k, v in arrived.items() if k.startswith("vehicle"))
        assert vehicle_rx > 0.9 * sent  # (a burst may overflow the router's UDP buffer)
        assert link.stats.tx_dropped > 0, "the client read nothing: frames must have been dropped"
        assert len(link.queued) <= TCP_QUEUE_BYTES
        # The stalled client cost the others nothing: the ground station got every frame.
        assert got_by_gcs == vehicle_rx
        # Now the client reads: every frame the router took for it arrives whole, in order.
        mav, good, bad, seqnrs = receiver(), 0, 0, []
        client.settimeout(0.05)
        deadline = time.monotonic() + 30.0
        while good < link.stats.tx_frames and time.monotonic() < deadline:
            router.poll(0.0)
            try:
                data = client.recv(1 << 16)
            except TimeoutError:
                continue
            for m in mav.parse_buffer(data) or []:
                if is_bad(m):
                    bad += 1
                else:
                    good += 1
                    seqnrs.append(m.seqnr)
        assert bad == 0 and good == link.stats.tx_frames
        assert seqnrs == sorted(set(seqnrs))  # (fewer than 65536 sent: no wrap)
        assert link.stats.tx_frames + link.stats.tx_dropped == vehicle_rx
    finally:
        for s in (gcs, vehicle, client):
            s.close()
        router.close()


def _drain_udp(sock: socket.socket, wait_s: float) -> int:
    """Datagrams read until none came for wait_s."""
    sock.settimeout(wait_s)  # 0: non-blocking
    n = 0
    while True:
        try:
            sock.recv(65536)
        except (TimeoutError, BlockingIOError):
            return n
        n += 1
