"""docker-compose.yml and the Dockerfile, checked statically (tests/test_compose.py runs them): the
compose file is valid against the Compose Specification's schema, every service's command is a
real quadlink command line, ports and key expressions agree with the code's defaults, and the
image installs exactly what the tests install."""

from __future__ import annotations

import json
import re
import subprocess
import sys
import tomllib
from pathlib import Path

import jsonschema
import pytest
import yaml

from quadlink.cli import build_parser
from quadlink.config import Config, load_config

ROOT = Path(__file__).resolve().parents[1]
COMPOSE = yaml.safe_load((ROOT / "docker-compose.yml").read_text())
SERVICES = COMPOSE["services"]
QUADLINK = {n: s for n, s in SERVICES.items() if s.get("image", "").startswith("quadlink")}


def test_the_compose_file_matches_the_compose_specification():
    # tests/data/compose-spec.json: compose-spec/compose-spec schema/compose-spec.json at
    # 170098ba07d9f53c383a41bfd4c5166b0a4529a6 (Apache-2.0).
    schema = json.loads((ROOT / "tests/data/compose-spec.json").read_text())
    jsonschema.Draft7Validator(schema).validate(COMPOSE)
    assert set(COMPOSE["services"]) == {"zenoh", "sitl", "bridge", "controller", "foxglove",
                                        "monitor"}  # fmt: skip
    assert all(SERVICES[n].get("profiles") == ["monitor"] for n in ("foxglove", "monitor"))


@pytest.mark.parametrize("name", sorted(QUADLINK))
def test_every_service_runs_a_real_quadlink_command(name):
    command = QUADLINK[name]["command"]
    build_parser().parse_args(command)  # every argument as the CLI reads it (exit 2 if not)
    run = subprocess.run([sys.executable, "-m", "quadlink", command[0], "--help"],
                         capture_output=True, text=True, timeout=60)  # fmt: skip
    assert run.returncode == 0 and "usage: quadlink" in run.stdout
    hc = QUADLINK[name].get("healthcheck")
    if hc is not None:
        assert hc["test"][:3] == ["CMD", "quadlink", "health"]
        build_parser().parse_args(hc["test"][2:])
        # Run every 5 s beside a real-time loop: it must not import the roles (numpy, scipy:
        # 0.7 s of CPU that the simulator felt as late steps).
        probe = ("import sys; from quadlink.cli import main; main(sys.argv[1:]); "
                 "print(sorted({'numpy', 'scipy'} & set(sys.modules)))")  # fmt: skip
        run = subprocess.run([sys.executable, "-c", probe, *hc["test"][2:]],
                             capture_output=True, text=True, timeout=60)  # fmt: skip
        assert run.stdout.splitlines()[-1] == "[]", run.stdout + run.stderr


def test_ports_and_key_expressions_agree_with_the_code():
    cfg = load_config(ROOT / "config/compose.toml")
    default = Config()
    s, b = COMPOSE["services"], QUADLINK
    assert f"--tcp-listen {cfg.sitl.port_base}" in " ".join(s["sitl"]["healthcheck"]["test"])
    assert f"--udp-bound {cfg.bridge.vehicle_port_base}" in " ".join(
        s["bridge"]["healthcheck"]["test"])  # fmt: skip
    ctl = b["controller"]["command"]
    assert ctl[ctl.index("--gcs") + 1] == f"bridge:{cfg.bridge.vehicle_port_base}"
    assert ctl[ctl.index("--host") + 1] == "sitl" and cfg.sitl.bind == "0.0.0.0"
    assert f"--tcp-connected {cfg.sitl.port_base}" in " ".join(
        s["controller"]["healthcheck"]["test"])  # fmt: skip
    assert cfg.sitl.port_base == default.sitl.port_base == 4560
    assert cfg.bridge.gcs == "host.docker.internal:14550"  # where QGroundControl listens
    assert cfg.bridge.offboard.endswith(":14540")
    assert "host.docker.internal:host-gateway" in s["bridge"]["extra_hosts"]
    host, port = cfg.zenoh.connect[0].removeprefix("tcp/").split(":")
    assert host in s and f"{port}:{port}" in s["zenoh"]["ports"] and cfg.zenoh.mode == "client"
    assert "5760:5760" in s["bridge"]["ports"] and "tcp-listen:0.0.0.0:5760" in cfg.bridge.endpoints
    pins = dict(ln.split("==") for ln in (ROOT / "constraints.txt").read_text().splitlines()
                if "==" in ln)  # fmt: skip
    zenoh = pins["eclipse-zenoh"]  # router = library, official or built here
    assert s["zenoh"]["image"] == f"${{ZENOH_IMAGE:-eclipse/zenoh:{zenoh}}}"
    assert "zv=\"$(sed -n 's/^eclipse-zenoh==//p'" in (ROOT / "scripts/docker-images").read_text()
    for svc in b.values():  # one config for all, where the image expects it
        assert svc["environment"]["QUADLINK_CONFIG"] == "/config/quadlink.toml"
        assert "./config/compose.toml:/config/quadlink.toml:ro" in svc["volumes"]


def test_the_image_installs_what_the_tests_install():
    docker = (ROOT / "Dockerfile").read_text()
    venv = (ROOT / "scripts/_venv.sh").read_text()
    project = tomllib.loads((ROOT / "pyproject.toml").read_text())
    py = project["project"]["requires-python"].removeprefix(">=")
    assert re.search(rf"^ARG BASE=python:{re.escape(py)}-slim$", docker, re.M)
    assert re.search(r"^FROM \$\{BASE\}$", docker, re.M)
    assert "suite=bookworm  # the Debian release whose python3 is 3.11" in (
        ROOT / "scripts/docker-images").read_text() and py == "3.11"  # fmt: skip
    # The runtime part of ... (test_compose checks the built image's pip freeze against it)
    assert "pip install -c constraints.txt -r /tmp/requirements.txt" in docker
    assert "pip install --no-deps --no-build-isolation ." in docker
    assert '-m pip install --quiet -c "$root/constraints.txt" -e "$root[dev]"' in venv  # this
    assert "COPY . /app/" in docker  # what .dockerignore lets in: every package's folder
    allowed = (ROOT / ".dockerignore").read_text().splitlines()
    for folder in project["tool"]["setuptools"]["package-dir"].values():
        assert f"!{folder}" in allowed
    user = re.findall(r"^USER (\S+)$", docker, re.M)
    assert user and user[-1] not in ("root", "0")
    assert "HEALTHCHECK" in docker and 'ENTRYPOINT ["quadlink"]' in docker
    build_parser().parse_args(["health", "--process"])
