"""The simulation's fast paths compute exactly what the direct computations do (issue 15 item 7):
the servo's per-period reference table, the plant steps that skip the measurement, the run
log's staged rows."""

from __future__ import annotations

import types

import numpy as np

from leadthrough.controller import BLOCKS
from leadthrough.loop.control_loop import CycleRecord
from leadthrough.scenario.runlog import RunLog, RunLogger
from leadthrough.sim.plant import Plant, PlantConfig
from leadthrough.sim.servo import JointServo


def test_the_servo_reference_table_gives_the_torques_of_the_direct_reference(panda):
    """steps_ahead = 4 looks the references of a period's steps up; steps_ahead = 1 computes
    every step but the first directly: the torques and integrals are the same bits, saturated
    steps and steps beyond the prepared ones included."""
    rng = np.random.default_rng(3)
    dt = 0.001
    table, direct = JointServo(panda, 40.0, dt, steps_ahead=4), JointServo(panda, 40.0, dt, steps_ahead=1)
    t, saturated = 0.0, 0
    for cycle in range(200):
        q_ref = np.array(panda.home) + rng.normal(0.0, 0.3, 7)
        qd_ref, u = rng.normal(0.0, 0.5, 7), rng.normal(0.0, 2.0, 7)
        for servo in (table, direct):
            servo.set_reference(t, q_ref, qd_ref, u if cycle % 2 else None)
        for _ in range(4 if cycle % 5 else 6):
            scale = 5.0 if cycle % 7 == 0 else 0.05
            q, qd = q_ref + rng.normal(0.0, scale, 7), rng.normal(0.0, 10.0 * scale, 7)
            a, b = table.torque(t, q, qd, np.zeros(7)), direct.torque(t, q, qd, np.zeros(7))
            assert a.tobytes() == b.tobytes()
            assert table.integral.tobytes() == direct.integral.tobytes()
            saturated += bool(np.any(np.abs(a) >= panda.tau_max))
            t = t + dt
    assert saturated > 20  # the conditional integration was exercised


def test_skipping_the_measurement_keeps_the_noise_stream(panda):
    cfg = PlantConfig(torque_noise=0.05, encoder_noise=1e-5, velocity_noise=1e-3, seed=4)
    every, skipping = Plant(panda, cfg), Plant(panda, cfg)
    for k in range(2100):  # past two noise blocks of 1024 steps
        if k % 4 != 3:
            skipping.skip_measurement()
        a, b = every.step(), skipping.step()
        assert a.q_true.tobytes() == b.q_true.tobytes()
        if k % 4 == 3:
            for name in ("q", "qd", "tau"):
                assert getattr(a, name).tobytes() == getattr(b, name).tobytes()


def test_staged_log_rows_equal_the_per_field_rows(panda):
    rng = np.random.default_rng(5)
    n = 7
    logs = [RunLog(10, n, panda.joint_names, BLOCKS) for _ in range(2)]
    staged, direct = RunLogger(logs[0], panda), RunLogger(logs[1], panda)
    for k in range(10):
        m = types.SimpleNamespace(q=rng.normal(size=n), qd=rng.normal(size=n), tau=rng.normal(size=n))
        cmd = types.SimpleNamespace(q_ref=rng.normal(size=n), qd_ref=rng.normal(size=n), wrench=rng.normal(size=6),
                                    min_distance=float(rng.normal()), state=1, majority=None, axis=2,
                                    motion_status=0, safety=0, cycle_time=1e-4, timing=rng.normal(size=len(BLOCKS)))
        truth = types.SimpleNamespace(q=rng.normal(size=n), qd=rng.normal(size=n), wrench=rng.normal(size=6),
                                      tcp_position=rng.normal(size=3), tcp_rotation=rng.normal(size=(3, 3)),
                                      tcp_twist=rng.normal(size=6), min_distance=0.3, contacts=k % 2,
                                      enabled=True, orientation=False, segment=1)
        staged.on_cycle(None, CycleRecord(k=k, t=0.004 * k, measurement=m, command=cmd, truth=truth))
        direct._staged[k] = False  # the per-field path, as for a cycle without a truth
        log = logs[1]
        log.q[k], log.qd[k], log.tau[k] = m.q, m.qd, m.tau
        log.q_ref[k], log.qd_ref[k], log.wrench_estimate[k] = cmd.q_ref, cmd.qd_ref, cmd.wrench
        log.q_true[k], log.qd_true[k], log.wrench_applied[k] = truth.q, truth.qd, truth.wrench
        log.tcp_position[k], log.tcp_rotation[k], log.tcp_twist[k] = (truth.tcp_position, truth.tcp_rotation,
                                                                       truth.tcp_twist)
        log.block_time[k] = cmd.timing
    assert not logs[0].q.any()  # staged: written at flush (the loop's on_stop)
    staged.on_stop(None, None)
    for name in RunLogger.STAGED:
        assert getattr(logs[0], name).tobytes() == getattr(logs[1], name).tobytes(), name
    assert logs[0].count == 10 and logs[0].contacts.tolist() == [k % 2 for k in range(10)]
