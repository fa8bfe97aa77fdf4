"""Shared fixtures: the paper's tables, small helpers that fly the plant in process, and a
vehicle (sitl + controller processes) with a pymavlink ground station."""

from __future__ import annotations

import os
from dataclasses import replace

import pytest

from quadlink.config import Config
from quadlink.controller.params import Table2
from quadlink.sitl.params import Rotors, Table1
from tests.vehicle_stack import vehicle_stack


def pytest_sessionstart(session: pytest.Session) -> None:
    """Compile the kernels once (13-16 s from cold, then loaded from numba's cache in under 1 s),
    before any test starts a process: each sitl or controller process then loads them instead
    of compiling inside a test's time limits."""
    from quadlink.controller import kernel as laws
    from quadlink.sitl import kernel, period, truth

    for warm in (kernel.warm, truth.warm, period.warm, laws.warm):
        warm()


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    """Two groups for `-n 2 --dist loadgroup` (scripts/run-tests): the real-time flights and
    the tests on the host's fixed ports (the compose stack's 14550, 5760, 7447; `quadlink up`'s
    14550), which mostly wait on the wall clock, run one at a time in one worker; the CPU-bound
    rest (lockstep flights, property tests) in the other."""
    for item in items:
        wall = item.get_closest_marker("wall") or item.get_closest_marker("docker")
        item.add_marker(pytest.mark.xdist_group("wall" if wall else "cpu"))


# The CPU-bound worker runs niced (its subprocesses inherit it): the wall-clock group's flights
# must keep real time, the lockstep ones only lose minutes. Under Docker's cgroup v1 default
# (cpu.shares 1024 for all containers together, as much as one busy process of the host's), the
# compose stack otherwise got a fraction of a core beside the lockstep flights and diverged.
CPU_GROUP_NICE = 10
_niced = False


def pytest_runtest_setup(item: pytest.Item) -> None:
    global _niced
    if _niced or "PYTEST_XDIST_WORKER" not in os.environ:
        return
    if not (item.get_closest_marker("wall") or item.get_closest_marker("docker")):
        os.nice(CPU_GROUP_NICE)
        _niced = True


@pytest.fixture
def table1() -> Table1:
    return Table1()


@pytest.fixture
def table1_no_drag() -> Table1:
    return replace(Table1(), k1=0.0, k2=0.0, k3=0.0, k4=0.0, k5=0.0, k6=0.0)


@pytest.fixture
def table2() -> Table2:
    return Table2()


@pytest.fixture
def rotors() -> Rotors:
    return Rotors()


@pytest.fixture
def cfg() -> Config:
    return Config()


@pytest.fixture
def stack(tmp_path):
    """sitl + `quadlink controller --vehicle` (fixed point, hybrid-bl) and a ground station."""
    with vehicle_stack(tmp_path, "--scenario", "fixed-point", "--controller", "hybrid-bl") as gcs:
        yield gcs
