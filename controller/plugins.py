"""Finding a user's control law: `package.module:factory`, or a name registered under the
entry-point group `quadlink.controllers`. I/O shell (imports the user's code).

A factory is called as factory(p, rotors, params) with the controller's nominal model
(sitl.params.Table1), the rotors (sitl.params.Rotors) and the parameters the configuration's
[law] table and PARAM_SET give (a dict; the law's own defaults for the rest), and returns a law
(controller.law.Law). controller.flight.make_laws builds it and checks what it built.
"""

from __future__ import annotations

import importlib
from collections.abc import Mapping
from importlib.metadata import entry_points
from typing import Any

from quadlink.common.schema import ConfigError
from quadlink.controller.config import ControllerSettings
from quadlink.controller.flight import CONTROLLERS, Laws, Plugin, make_laws

GROUP = "quadlink.controllers"
CONTROLLER_HELP = (
    "hybrid (the paper's, sign()), hybrid-bl (boundary layer), pid (baseline), geometric "
    "(Lee et al.'s SE(3) law), "
    f"a plug-in registered under {GROUP}, or package.module:factory"
)


def installed() -> list[str]:
    """The names registered under GROUP."""
    return sorted(ep.name for ep in entry_points(group=GROUP))


def find_factory(name: str) -> Any:
    """The factory `name` refers to; ConfigError (one line) when it refers to nothing."""
    if ":" not in name:
        found = [ep for ep in entry_points(group=GROUP) if ep.name == name]
        if not found:
            raise ConfigError(
                f"controller {name!r}: not a built-in ({', '.join(CONTROLLERS)}), not an entry "
                f"point of {GROUP} (installed: {', '.join(installed()) or 'none'}), and not "
                "package.module:factory")  # fmt: skip
        name = found[0].value
    module, _, attr = name.partition(":")
    try:
        obj: Any = importlib.import_module(module)
    except Exception as e:  # the user's module: whatever stops its import
        raise ConfigError(f"controller {name!r}: cannot import {module}: "
                          f"{type(e).__name__}: {e}") from None  # fmt: skip
    for part in attr.split("."):
        if not hasattr(obj, part):
            raise ConfigError(f"controller {name!r}: {module} has no {attr}")
        obj = getattr(obj, part)
    if not callable(obj):
        raise ConfigError(f"controller {name!r}: {attr} is not callable")
    return obj


def load_plugin(name: str, params: Mapping[str, float]) -> Plugin | None:
    """The plug-in `name` names, with its parameters; None for a built-in law."""
    if name in CONTROLLERS:
        return None
    return Plugin(name, find_factory(name), dict(params))


def load_laws(name: str, cfg: ControllerSettings) -> Laws:
    """The law `name` names (a built-in or a plug-in, its parameters from [law]), built and
    checked: ConfigError (one line) otherwise, before anything starts."""
    plugin = load_plugin(name, cfg.law)
    try:
        return make_laws(name, cfg.nominal, cfg.gains, cfg.pid, cfg.rotor, plugin, cfg.geometric)
    except ValueError as e:
        raise ConfigError(str(e)) from None
