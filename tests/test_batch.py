"""Batch simulation (quadlink.batch): every vehicle of a batch flies what quadlink.simulate flies,
bit for bit, for every built-in law, scenario and disturbance kind it takes, with a motor lag
and on the ground; vehicles do not see each other; the thread count changes nothing."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from quadlink import batch
from quadlink.common import compiled, noise
from quadlink.config import Config
from quadlink.simulate import simulate

LAWS = ("hybrid", "hybrid-bl", "pid", "geometric")


def logged(run) -> np.ndarray:
    """simulate's log in batch.LOG_COLUMNS' order."""
    return run.log[:, [run.columns.index(c) for c in batch.LOG_COLUMNS]]


@pytest.mark.parametrize("law", LAWS)
@pytest.mark.parametrize(("scenario", "kind"), [("fixed-point", "table3"), ("spiral", "none"),
                                                ("takeoff", "dryden")])  # fmt: skip
def test_each_vehicle_flies_what_simulate_flies_bit_for_bit(law, scenario, kind):
    cfg = Config()
    want = simulate(cfg, scenario, law, kind)
    fleet, refs = batch.configured(cfg, scenario, law, kind, n=3)
    X, log = batch.run(fleet, refs, cfg.rotor, cfg.sim.control_dt_us, cfg.sim.physics_dt_us,
                       cfg.sim.substeps, logged=True)  # fmt: skip
    for i in range(3):
        assert np.array_equal(log[i], logged(want)), (law, i)
    assert np.abs(X[0, :3] - want.log[-1, 1:4]).max() < 0.1  # and it flew on from there


@pytest.mark.parametrize("law", LAWS)
def test_a_motor_lag_and_the_random_disturbance_too(law):
    """tau > 0 takes plant_advance's other path (each step at its midpoint's rotor speeds)."""
    cfg = replace(Config(), rotor=replace(Config().rotor, tau=0.03))
    cfg = replace(cfg, fixed_point=replace(cfg.fixed_point, duration_s=6.0))
    want = simulate(cfg, "fixed-point", law, "random")
    fleet, refs = batch.configured(cfg, "fixed-point", law, "random")
    _, log = batch.run(fleet, refs, cfg.rotor, cfg.sim.control_dt_us, cfg.sim.physics_dt_us,
                       cfg.sim.substeps, logged=True)  # fmt: skip
    assert np.array_equal(log[0], logged(want))


def test_vehicles_of_one_batch_do_not_see_each_other():
    """Four vehicles with four plants, gains and windows: each flies as it flies alone."""
    cfg = Config()
    cfg = replace(cfg, spiral=replace(cfg.spiral, duration_s=4.0))
    fleet, refs = batch.configured(cfg, "spiral", "hybrid-bl", "table3", n=4)
    rng = np.random.default_rng(1)
    fleet = fleet._replace(P=fleet.P * rng.uniform(0.9, 1.1, fleet.P.shape),
                           G=fleet.G * np.where(np.arange(fleet.G.shape[1]) < 7, rng.uniform(
                               0.8, 1.2, fleet.G.shape), 1.0),
                           DW=fleet.DW * [[0.5], [1.0], [1.5], [2.0]])  # fmt: skip
    args = (refs, cfg.rotor, cfg.sim.control_dt_us, cfg.sim.physics_dt_us, cfg.sim.substeps)
    X, log = batch.run(fleet, *args, logged=True)
    for i in range(4):
        one = batch.Fleet(*(f[i : i + 1] if isinstance(f, np.ndarray) and f.ndim and
                            f.shape[0] == 4 else f for f in fleet))  # fmt: skip
        Xi, log_i = batch.run(one, *args, logged=True)
        assert np.array_equal(log_i[0], log[i]) and np.array_equal(Xi[0], X[i])
    assert len({round(float(x), 9) for x in X[:, 0]}) == 4  # and they did differ


@pytest.mark.skipif(not compiled.JIT, reason="threads are numba's")
def test_the_thread_count_changes_nothing():
    import numba

    cfg = Config()
    cfg = replace(cfg, fixed_point=replace(cfg.fixed_point, duration_s=3.0))
    fleet, refs = batch.configured(cfg, "fixed-point", "geometric", "table3", n=16)
    fleet = fleet._replace(sigma=np.tile([0.01] * 12 + [1.0], (16, 1)), seeds=np.arange(16))
    args = (refs, cfg.rotor, cfg.sim.control_dt_us, cfg.sim.physics_dt_us, cfg.sim.substeps)
    was = numba.get_num_threads()
    try:
        numba.set_num_threads(1)
        one, _ = batch.run(fleet, *args)
        numba.set_num_threads(was)
        many, _ = batch.run(fleet, *args)
    finally:
        numba.set_num_threads(was)
    assert np.array_equal(one, many)
    assert len({float(x) for x in one[:, 0]}) == 16  # each vehicle its own noise


def test_the_noise_is_standard_normal_and_the_same_in_python_and_compiled():
    z = np.array([noise.gauss(7, k, j) for k in range(4000) for j in range(12)])
    assert abs(z.mean()) < 0.02 and abs(z.std() - 1.0) < 0.02
    assert noise.gauss(7, 3, 2) != noise.gauss(8, 3, 2) != noise.gauss(7, 4, 2)
    if compiled.JIT:
        import numba

        compiled_gauss = numba.njit(noise.gauss)
        assert all(compiled_gauss(s, k, j) == noise.gauss(s, k, j)
                   for s in (0, 5, 2**40) for k in (0, 9, 12345) for j in range(12))  # fmt: skip


def test_the_thrust_limit_flies_the_same_in_the_batch():
    """[gains] thrust_max (paper-notes 7's limit, the tuned profile sets it): still bit for bit."""
    cfg = Config()
    cfg = replace(cfg, gains=replace(cfg.gains, thrust_max=8.0),
                  spiral=replace(cfg.spiral, duration_s=5.0))  # fmt: skip
    want = simulate(cfg, "spiral", "hybrid-bl", "table3")
    fleet, refs = batch.configured(cfg, "spiral", "hybrid-bl", "table3")
    _, log = batch.run(fleet, refs, cfg.rotor, cfg.sim.control_dt_us, cfg.sim.physics_dt_us,
                       cfg.sim.substeps, logged=True)  # fmt: skip
    assert np.array_equal(log[0], logged(want))
