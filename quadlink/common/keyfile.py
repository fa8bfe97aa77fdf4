"""PX4's signing key file, mavlink-signing-key.bin: the key (32 bytes), then the timestamp
(uint64, little-endian), 40 bytes in all, mode 0600 (PX4-Autopilot
docs/en/mavlink/message_signing.md). I/O shell around quadlink.common.signing."""

from __future__ import annotations

import os
from pathlib import Path

from quadlink.common.schema import ConfigError
from quadlink.common.signing import KEY_BYTES, Signing


def read_key_file(path: Path) -> Signing:
    """PX4's mavlink-signing-key.bin: the key (32 bytes), then the timestamp (uint64 LE). An
    absent file is signing off; any other length is an error (ValueError)."""
    if not path.exists():
        return Signing()
    data = path.read_bytes()
    if len(data) != KEY_BYTES + 8:
        raise ValueError(f"{path}: {len(data)} bytes; a signing key file is 40 (key, timestamp)")
    return Signing(key=data[:KEY_BYTES], timestamp=int.from_bytes(data[KEY_BYTES:], "little"))


def ground_station_key(path: str | None) -> bytes | None:
    """The key a ground-station client signs with, from the vehicle's key file (None: no file
    given, or signing off); ConfigError when the file is unreadable."""
    if not path:
        return None
    try:
        s = read_key_file(Path(path))
    except (OSError, ValueError) as e:
        raise ConfigError(f"signing key: {e}") from None
    return s.key if s.on else None


def write_key_file(path: Path, s: Signing) -> None:
    """The key and timestamp written whole (a temporary file renamed), mode 0600 as PX4's."""
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(path.suffix + ".tmp")
    fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o600)
    with os.fdopen(fd, "wb") as f:
        f.write(s.key + s.timestamp.to_bytes(8, "little"))
    tmp.replace(path)
