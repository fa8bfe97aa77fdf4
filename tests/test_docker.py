"""docker-compose.yml and the Dockerfile. The compose file, checked statically (test_compose.py runs
the stack): valid against the Compose Specification's schema, every service's command a
real quadlink command line, ports and key expressions agreeing with the code's defaults. The
image, built as compose builds it and run (marked docker): it installs what the tests install."""

from __future__ import annotations

import json
import re
import subprocess
import sys
import tomllib
from importlib import metadata
from pathlib import Path

import jsonschema
import pytest
import yaml
from packaging.requirements import Requirement
from packaging.specifiers import SpecifierSet
from packaging.utils import canonicalize_name

from quadlink.cli import build_parser
from quadlink.config import Config, load_config
from tests.docker_check import WHY_NOT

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


def substituted(arg: str) -> str:
    """An argument as compose passes it with the variable unset: ${NAME:-default} -> default."""
    return re.sub(r"\$\{\w+:-([^}]*)\}", r"\1", arg)


@pytest.mark.parametrize("name", sorted(QUADLINK))
def test_every_service_runs_a_real_quadlink_command(name):
    command = [substituted(a) for a in QUADLINK[name]["command"]]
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
    assert ctl[ctl.index("--controller") + 1] == "${QUADLINK_CONTROLLER:-hybrid-bl}"
    assert ctl[ctl.index("--gcs") + 1] == f"bridge:{cfg.bridge.vehicle_port_base}"
    assert ctl[ctl.index("--host") + 1] == "sitl" and cfg.sitl.bind == "0.0.0.0"
    assert f"--tcp-connected {cfg.sitl.port_base}" in " ".join(
        s["controller"]["healthcheck"]["test"])  # fmt: skip
    assert cfg.sitl.port_base == default.sitl.port_base == 4560
    assert cfg.bridge.gcs == "host.docker.internal:14550"  # where QGroundControl listens
    assert cfg.bridge.offboard.endswith(":14540")
    assert "host.docker.internal:host-gateway" in s["bridge"]["extra_hosts"]
    host, port = cfg.zenoh.connect[0].removeprefix("tcp/").split(":")
    assert host in s and f"{LOOPBACK}:{port}:{port}" in s["zenoh"]["ports"]
    assert cfg.zenoh.mode == "client"
    assert f"{LOOPBACK}:5760:5760" in s["bridge"]["ports"]
    assert "tcp-listen:0.0.0.0:5760" in cfg.bridge.endpoints
    pins = dict(ln.split("==") for ln in (ROOT / "constraints.txt").read_text().splitlines()
                if "==" in ln)  # fmt: skip
    zenoh = pins["eclipse-zenoh"]  # router = library, official or built here
    assert s["zenoh"]["image"] == f"${{ZENOH_IMAGE:-eclipse/zenoh:{zenoh}}}"
    assert "zv=\"$(sed -n 's/^eclipse-zenoh==//p'" in (ROOT / "scripts/docker-images").read_text()
    for svc in b.values():  # one config for all, where the image expects it
        assert svc["environment"]["QUADLINK_CONFIG"] == "/config/quadlink.toml"
        assert "./config/compose.toml:/config/quadlink.toml:ro" in svc["volumes"]


LOOPBACK = "${QUADLINK_PUBLISH:-127.0.0.1}"


def test_compose_publishes_on_loopback_only_and_never_the_hil_link():
    for name, svc in COMPOSE["services"].items():
        for port in svc.get("ports", []):
            assert port.startswith(f"{LOOPBACK}:"), (name, port)
    assert "ports" not in COMPOSE["services"]["sitl"]
    assert COMPOSE["services"]["sitl"]["networks"] == ["hil"]


def test_the_routers_access_rules_are_the_bridges_defaults():
    """docker/zenohd.json5 is bridge.zsession.router_config of [zenoh]'s defaults: cmd/*
    refused to every client, as the local bridge refuses it."""
    from quadlink.bridge.params import ZenohConfig
    from quadlink.bridge.zsession import router_config

    text = (ROOT / "docker" / "zenohd.json5").read_text()
    body = "\n".join(ln for ln in text.splitlines() if not ln.startswith("//"))
    assert json.loads(body) == router_config(ZenohConfig())
    assert COMPOSE["services"]["zenoh"]["command"] == ["-c", "/zenohd.json5"]
    assert "./docker/zenohd.json5:/zenohd.json5:ro" in COMPOSE["services"]["zenoh"]["volumes"]


def docker(*args: str, timeout: float = 120.0) -> str:
    """What `docker args` printed; it must succeed."""
    r = subprocess.run(["docker", *args], capture_output=True, text=True, timeout=timeout)
    assert r.returncode == 0, f"docker {' '.join(args)}: {r.stdout[-2000:]}{r.stderr[-3000:]}"
    return r.stdout


@pytest.fixture(scope="module")
def image() -> str:
    """The quadlink image as docker-compose.yml builds it (its context, its BASE argument, its
    tag), on the base scripts/docker-images makes without a registry (tests/test_compose.py's
    base; on a fresh machine that script also builds zenohd, about ten minutes, once)."""
    made = subprocess.run([str(ROOT / "scripts/docker-images")], capture_output=True, text=True,
                          timeout=3600)  # fmt: skip
    assert made.returncode == 0, made.stderr[-3000:]
    env = dict(kv.split("=", 1) for kv in made.stdout.split()[-2:])  # QUADLINK_BASE, ZENOH_IMAGE
    build, tag = SERVICES["sitl"]["build"], SERVICES["sitl"]["image"]
    assert build["args"]["BASE"].startswith("${QUADLINK_BASE:-")
    docker("build", "-q", "--build-arg", f"BASE={env['QUADLINK_BASE']}", "-t", tag,
           str(ROOT / build["context"]), timeout=3000)  # fmt: skip
    return tag


def runtime_closure(requirements: list[str]) -> dict[str, str]:
    """Every distribution the requirements pull in, transitively, with the version installed in
    the environment running the tests (markers evaluated here, extras only where asked)."""
    out, seen = {}, set()
    todo = [(Requirement(r), "") for r in requirements]  # (requirement, the extra it is under)
    while todo:
        req, under = todo.pop()
        if req.marker is not None and not req.marker.evaluate({"extra": under}):
            continue
        name = canonicalize_name(req.name)
        for extra in ("", *sorted(req.extras)):
            if (name, extra) not in seen:
                seen.add((name, extra))
                dist = metadata.distribution(req.name)
                out[name] = dist.version
                todo += [(Requirement(r), extra) for r in dist.requires or ()]
    return out


# Run in the image from its working directory, where /app (the build's copy) is not on sys.path.
PROBE = """import json, os, sys, importlib
mods = ("quadlink", "quadlink.sitl", "quadlink.controller", "quadlink.bridge")
print(json.dumps({"python": sys.version_info[:2], "uid": os.getuid(),
                  "files": {m: importlib.import_module(m).__file__ for m in mods}}))"""


@pytest.mark.docker
@pytest.mark.timeout(3600)
@pytest.mark.skipif(WHY_NOT is not None, reason=str(WHY_NOT))
def test_the_image_installs_what_the_tests_install(image):
    """The built image has the project's runtime dependencies, all of them and nothing more (no
    dev extra), each at the version this test environment runs, which is constraints.txt's pin;
    on the CPython minor version the tests run on; the project installed (not the build's copy),
    every package the project maps importable; and it runs as its users run it: not as root,
    `quadlink` as the entrypoint, its own health check passing in a fresh container."""
    project = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
    python = ("run", "--rm", "--entrypoint", "python", image)
    listed = json.loads(docker(*python, "-m", "pip", "list", "--format=json"))
    have = {canonicalize_name(d["name"]): d["version"] for d in listed}
    assert have.pop("quadlink", None) == project["version"]
    example = tomllib.loads((ROOT / "examples/pd-law/pyproject.toml").read_text())["project"]
    assert have.pop(example["name"], None) == example["version"]  # `--controller pd`
    for tool in ("pip", "setuptools", "wheel"):  # the image's build tools, not the project's
        have.pop(tool, None)
    want = runtime_closure(project["dependencies"])
    assert "numba" in want and "llvmlite" in want and "pytest" not in want  # the closure works
    missing = {n: v for n, v in want.items() if n not in have}
    extra = {n: v for n, v in have.items() if n not in want}
    other = {n: (have[n], v) for n, v in want.items() if n in have and have[n] != v}
    assert not missing and not extra and not other, (
        f"missing {missing}, not in the tests' runtime {extra}, (image, tests) {other}"
    )
    pins = dict(ln.split("==") for ln in (ROOT / "constraints.txt").read_text().splitlines()
                if "==" in ln)  # fmt: skip
    pins = {canonicalize_name(n): v for n, v in pins.items()}
    assert {n: pins.get(n) for n in want} == want  # the tests run the pins: so does the image
    docker(*python, "-m", "pip", "check")  # every requirement of every package met
    probe = json.loads(docker(*python, "-c", PROBE))
    assert tuple(probe["python"]) == sys.version_info[:2]
    assert SpecifierSet(project["requires-python"]).contains(".".join(map(str, probe["python"])))
    assert probe["uid"] != 0
    for mod, path in probe["files"].items():
        assert "/site-packages/" in path and not path.startswith("/app/"), (mod, path)
    assert docker("run", "--rm", image, "--help").startswith("usage: quadlink")  # entrypoint
    config = json.loads(docker("image", "inspect", image))[0]["Config"]
    check = config["Healthcheck"]["Test"]
    assert check[0] == "CMD"
    build_parser().parse_args(check[2:])  # a real quadlink command line
    docker("run", "--rm", "--entrypoint", check[1], image, *check[2:])  # exits 0: healthy
    flown = docker("run", "--rm", image, "simulate", "--controller", "pd", "--duration", "1",
                   "--no-figures", "--quiet")  # fmt: skip
    assert "spiral / pd / disturbance none: 1 s simulated" in flown  # the example plug-in
