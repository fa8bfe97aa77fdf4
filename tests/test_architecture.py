"""The functional core does no I/O: PURE modules import no sockets, clock, threads or
middleware (STYLE.md 7.1)."""

from __future__ import annotations

import ast
import importlib.util

import pytest

PURE = [
    "sitl.params", "sitl.dynamics", "sitl.mixing", "sitl.integrate", "sitl.plant",
    "sitl.disturbances", "sitl.simulate", "controller.params", "controller.laws",
    "controller.allocation", "controller.references", "controller.pid", "controller.metrics",
    "sitl.frames", "sitl.sensors", "bridge.mavlink_codec", "controller.flight",
    "controller.estimator", "controller.modes", "controller.params_mav", "controller.mission",
    "bridge.routing", "bridge.params",
]  # fmt: skip
FORBIDDEN = {
    "socket",
    "asyncio",
    "threading",
    "time",
    "pymavlink",
    "zenoh",
    "subprocess",
    "random",
    "os",
    "matplotlib",
    "tqdm",
}


def imported_top_level_names(source: str) -> set[str]:
    names = set()
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.Import):
            names |= {a.name.split(".")[0] for a in node.names}
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            names.add(node.module.split(".")[0])
    return names


@pytest.mark.parametrize("module", PURE)
def test_pure_modules_do_no_io(module):
    spec = importlib.util.find_spec(module)
    source = spec.loader.get_source(module)
    assert imported_top_level_names(source).isdisjoint(FORBIDDEN)
