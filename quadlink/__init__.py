"""quadlink: a MAVLink software-in-the-loop bridge for the paper's hybrid quadcopter controller.

Layers, each importing only those below it (tests/test_architecture.py holds them to it):

    top        quadlink.cli, quadlink.up, quadlink.simulate / output / report (in process),
               quadlink.missions / mission_runner, quadlink.config (the one file), health
    processes  quadlink.bridge      (knows only the wire: no sitl, no controller)
               quadlink.controller  (may use quadlink.sitl's pure model as its nominal model)
               quadlink.sitl        (the plant and simulator: no controller, no bridge)
    bottom     quadlink.common      (MAVLink codec and framing, frames and geodesy, config
                                     tables, fault counting, the processes' shell helpers)
"""

from quadlink.common.version import VERSION as __version__

__all__ = ["__version__"]
