"""Whether Docker can run here: asked once, by the tests that build or run images."""

from __future__ import annotations

import shutil
import subprocess


def _docker_ok() -> str | None:
    """Why Docker cannot run here, or None."""
    if shutil.which("docker") is None:
        return "no docker command"
    r = subprocess.run(["docker", "info"], capture_output=True, text=True, timeout=60)
    return None if r.returncode == 0 else f"docker info failed: {r.stderr.strip()[:200]}"


WHY_NOT = _docker_ok()
