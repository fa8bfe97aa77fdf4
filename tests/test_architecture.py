"""The layers point one way (README, Layout) and the functional core does no I/O (STYLE.md 7.1).

    top         quadlink.cli, .up, .simulate, .output, .report, .missions, .mission_runner,
                .config, .health
    processes   quadlink.bridge        imports common only
                quadlink.controller    imports common, and quadlink.sitl's PURE model
                quadlink.sitl          imports common only
    bottom      quadlink.common        imports nothing of quadlink above it

Every import of every module is read (function-level ones included); an import of a layer that
ALLOWED does not list for the importer fails the test, naming both modules.
"""

from __future__ import annotations

import ast
import importlib
import pkgutil
import subprocess
import sys
import tomllib
import zipfile
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = (
    "quadlink", "quadlink.common", "quadlink.sitl", "quadlink.controller", "quadlink.bridge"
)  # fmt: skip

# quadlink.common.compiled reads files, but only the package's own sources: numba's cache key.
PURE = {
    "quadlink.common.frames", "quadlink.common.mavlink_codec", "quadlink.common.schema",
    "quadlink.common.compiled", "quadlink.common.mavlink_enums", "quadlink.controller.kernel",
    "quadlink.sitl.params", "quadlink.sitl.dynamics", "quadlink.sitl.mixing",
    "quadlink.sitl.integrate", "quadlink.sitl.plant", "quadlink.sitl.disturbances",
    "quadlink.sitl.sensors", "quadlink.sitl.config", "quadlink.sitl.kernel",
    "quadlink.sitl.truth", "quadlink.sitl.period",
    "quadlink.controller.params", "quadlink.controller.laws", "quadlink.controller.allocation",
    "quadlink.controller.references", "quadlink.controller.pid", "quadlink.controller.metrics",
    "quadlink.controller.flight", "quadlink.controller.estimator", "quadlink.controller.modes",
    "quadlink.controller.params_mav", "quadlink.controller.mission", "quadlink.controller.config",
    "quadlink.controller.battery", "quadlink.controller.geofence", "quadlink.controller.follow",
    "quadlink.controller.calibration", "quadlink.controller.commander",
    "quadlink.controller.setpoints", "quadlink.controller.commands",
    "quadlink.controller.shaping", "quadlink.common.flight_modes", "quadlink.controller.law",
    "quadlink.controller.geometric", "quadlink.common.noise", "quadlink.batch",
    "quadlink.controller.failures",
    "quadlink.uncertainty", "quadlink.common.signing",
    "quadlink.bridge.routing", "quadlink.bridge.params", "quadlink.bridge.impair",
    "quadlink.simulate",
}  # fmt: skip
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

# (importer's layer, imported layer). "sitl model" is quadlink.sitl's PURE modules: the
# controller's nominal model of the plant, never the simulator's server or command line (and
# the model itself never imports those either).
ALLOWED = {
    ("common", "common"),
    ("sitl", "common"), ("sitl", "sitl"), ("sitl", "sitl model"),
    ("sitl model", "common"), ("sitl model", "sitl model"),
    ("controller", "common"), ("controller", "controller"), ("controller", "sitl model"),
    ("bridge", "common"), ("bridge", "bridge"),
    *(("top", layer) for layer in ("common", "sitl", "sitl model", "controller", "bridge", "top")),
}  # fmt: skip


def layer(module: str) -> str:
    """The layer a quadlink module belongs to."""
    parts = module.split(".")
    if len(parts) > 1 and parts[1] in ("common", "sitl", "controller", "bridge"):
        if parts[1] == "sitl" and module in PURE:
            return "sitl model"
        return parts[1]
    return "top"


def modules() -> list[str]:
    """Every module of the installed quadlink, found through the import system."""
    found = []
    for pkg in PACKAGES:
        found.append(pkg)
        path = importlib.import_module(pkg).__path__
        found += [f"{pkg}.{m.name}" for m in pkgutil.iter_modules(path) if not m.ispkg]
    return found


def imports(module: str) -> list[tuple[str, int]]:
    """(imported module, line) for every import statement in `module`, resolved to a module
    where `from package import name` names a submodule."""
    spec = importlib.util.find_spec(module)
    tree = ast.parse(spec.loader.get_source(module))
    out = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            out += [(a.name, node.lineno) for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            assert node.level == 0, f"{module}:{node.lineno}: relative import"
            package = node.module.startswith("quadlink") and importlib.util.find_spec(
                node.module).submodule_search_locations is not None  # fmt: skip
            for a in node.names:
                sub = f"{node.module}.{a.name}"
                is_module = package and importlib.util.find_spec(sub) is not None
                out.append((sub if is_module else node.module, node.lineno))
    return out


@pytest.mark.parametrize("module", modules())
def test_imports_point_down_the_layers(module):
    src = layer(module)
    wrong = [
        f"{module}:{line} ({src}) imports {name} ({layer(name)})"
        for name, line in imports(module)
        if name.split(".")[0] == "quadlink" and (src, layer(name)) not in ALLOWED
    ]
    assert not wrong, "\n".join(wrong)


@pytest.mark.parametrize("module", sorted(PURE))
def test_pure_modules_do_no_io(module):
    names = imports(module)
    assert {n.split(".")[0] for n, _ in names}.isdisjoint(FORBIDDEN)
    impure = [f"{module}:{line} imports {n}" for n, line in names
              if n.startswith("quadlink.") and n not in PURE]  # fmt: skip
    assert not impure, "\n".join(impure)


def test_nothing_imports_the_old_top_level_names():
    """sitl, controller and bridge exist only as quadlink.sitl, .controller, .bridge; the tests
    and benchmarks import them so too (pytest's rootdir on sys.path would hide a slip)."""
    wrong = []
    for path in sorted((*ROOT.glob("tests/**/*.py"), *ROOT.glob("bench/*.py"))):
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.Import):
                names = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom) and node.module:
                names = [node.module]
            else:
                continue
            wrong += [f"{path.relative_to(ROOT)}:{node.lineno}: {n}" for n in names
                      if n.split(".")[0] in ("sitl", "controller", "bridge")]  # fmt: skip
    assert not wrong, "\n".join(wrong)


def test_every_package_folder_is_installed():
    """A folder with an __init__.py that pyproject.toml does not list would be missing from
    the installed quadlink."""
    setup = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]
    assert tuple(setup["packages"]) == PACKAGES
    folders = {f"quadlink.{p.parent.name}" for p in ROOT.glob("*/__init__.py")} - {
        "quadlink.quadlink", "quadlink.tests"}  # fmt: skip
    folders |= {f"quadlink.{p.parent.name}" for p in ROOT.glob("quadlink/*/__init__.py")}
    assert folders | {"quadlink"} == set(PACKAGES)
    for pkg, folder in setup["package-dir"].items():
        assert Path(importlib.import_module(pkg).__file__).parent == ROOT / folder


def test_quadlink_is_the_only_import_name(tmp_path):
    """The wheel pip builds holds quadlink and its dist-info and nothing else at its top level;
    outside the source tree `import sitl` fails (it is quadlink.sitl)."""
    subprocess.run([sys.executable, "-m", "pip", "wheel", "--quiet", "--no-deps", "-w",
                    str(tmp_path), str(ROOT)], check=True, timeout=240)  # fmt: skip
    (wheel,) = tmp_path.glob("quadlink-*.whl")
    top = {name.split("/")[0] for name in zipfile.ZipFile(wheel).namelist()}
    assert top == {"quadlink", wheel.name.split("-py3")[0] + ".dist-info"}
    for old in ("sitl", "controller", "bridge"):
        r = subprocess.run([sys.executable, "-c", f"import {old}"], cwd=tmp_path,
                           capture_output=True, text=True, timeout=60)  # fmt: skip
        assert r.returncode != 0 and "No module named" in r.stderr
