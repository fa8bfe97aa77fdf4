"""Zenoh over TLS on loopback: the bridge listens on a tls/ endpoint with a certificate this
test makes (its own certificate authority, the server's name 127.0.0.1 and localhost); a monitor
that trusts the authority gets the vehicle's telemetry, one that trusts another authority
gets nothing (no connection: a get has no reply)."""

from __future__ import annotations

import datetime
import ipaddress
from pathlib import Path

import pytest
from cryptography import x509
from cryptography.hazmat.primitives import hashes, serialization
from cryptography.hazmat.primitives.asymmetric import ec
from cryptography.x509.oid import NameOID

from quadlink.bridge.params import ZenohConfig
from quadlink.bridge.zsession import open_session
from tests.test_bridge import get_json
from tests.vehicle_stack import Gcs, bridged_stack, free_tcp_port


def authority(out: Path, name: str) -> tuple[Path, x509.Certificate, ec.EllipticCurvePrivateKey]:
    """A certificate authority: (its PEM file, certificate, key)."""
    key = ec.generate_private_key(ec.SECP256R1())
    subject = x509.Name([x509.NameAttribute(NameOID.COMMON_NAME, name)])
    now = datetime.datetime.now(datetime.UTC)
    cert = (x509.CertificateBuilder().subject_name(subject).issuer_name(subject)
            .public_key(key.public_key()).serial_number(x509.random_serial_number())
            .not_valid_before(now - datetime.timedelta(minutes=5))
            .not_valid_after(now + datetime.timedelta(days=1))
            .add_extension(x509.BasicConstraints(ca=True, path_length=None), critical=True)
            .sign(key, hashes.SHA256()))  # fmt: skip
    path = out / f"{name}.pem"
    path.write_bytes(cert.public_bytes(serialization.Encoding.PEM))
    return path, cert, key


def server_certificate(out: Path, ca: x509.Certificate, ca_key) -> tuple[Path, Path]:
    """The listening side's certificate (127.0.0.1 and localhost) signed by ca, and its key."""
    key = ec.generate_private_key(ec.SECP256R1())
    now = datetime.datetime.now(datetime.UTC)
    names = [x509.DNSName("localhost"), x509.IPAddress(ipaddress.ip_address("127.0.0.1"))]
    cert = (x509.CertificateBuilder()
            .subject_name(x509.Name([x509.NameAttribute(NameOID.COMMON_NAME, "localhost")]))
            .issuer_name(ca.subject).public_key(key.public_key())
            .serial_number(x509.random_serial_number())
            .not_valid_before(now - datetime.timedelta(minutes=5))
            .not_valid_after(now + datetime.timedelta(days=1))
            .add_extension(x509.SubjectAlternativeName(names), critical=False)
            .sign(ca_key, hashes.SHA256()))  # fmt: skip
    cert_path, key_path = out / "server.pem", out / "server.key"
    cert_path.write_bytes(cert.public_bytes(serialization.Encoding.PEM))
    key_path.write_bytes(key.private_bytes(serialization.Encoding.PEM,
                                           serialization.PrivateFormat.PKCS8,
                                           serialization.NoEncryption()))  # fmt: skip
    return cert_path, key_path


def test_a_monitor_that_trusts_the_authority_reads_the_vehicle_over_tls_and_no_other(tmp_path):
    ca_path, ca, ca_key = authority(tmp_path, "quadlink-test-ca")
    other_ca, _, _ = authority(tmp_path, "someone-else")
    cert, key = server_certificate(tmp_path, ca, ca_key)
    endpoint = f"tls/localhost:{free_tcp_port()}"
    config = (f'[zenoh]\nlisten = ["{endpoint}"]\ntls_certificate = "{cert}"\n'
              f'tls_private_key = "{key}"\n')  # fmt: skip
    gcs = Gcs()
    with bridged_stack(tmp_path, [gcs], config):
        gcs.next("LOCAL_POSITION_NED")
        trusted = ZenohConfig(listen=(endpoint,), tls_root_ca=str(ca_path))
        with open_session(trusted, listens=False) as z:
            ok, state = get_json(z, "quadlink/vehicle0/telemetry/state", timeout_s=10.0)
            assert ok and len(state["position_ned"]) == 3
        stranger = ZenohConfig(listen=(endpoint,), tls_root_ca=str(other_ca))
        # Nothing answers: no session was established.
        with open_session(stranger, listens=False) as z, pytest.raises(TimeoutError):
            get_json(z, "quadlink/vehicle0/telemetry/state", timeout_s=3.0)
