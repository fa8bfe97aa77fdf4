"""Shared fixtures: the paper's tables and small helpers that fly the plant in process."""

from __future__ import annotations

from dataclasses import replace

import pytest

from quadlink.config import Config
from quadlink.controller.params import Table2
from quadlink.sitl.params import Rotors, Table1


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
