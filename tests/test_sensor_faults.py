"""Test-time sensor faults and noise levels: dead, stuck and offset sensors, the relative noise."""

from __future__ import annotations

import dataclasses
import re

import numpy as np
import pytest

from rcnav.env.robot import SensorParams
from rcnav.env.simulator import SimParams, Simulator, read_sensors, sample_poses
from rcnav.env.world import load_world
from rcnav.errors import ConfigError

E2 = load_world("e2")


def run(sensors: SensorParams, seed: int = 3, steps: int = 300):
    """Readings (T, B, 8) and poses (T, B, 3) of 6 robots under fixed random commands (open loop:
    the readings do not steer), noise drawn from `seed`."""
    rng = np.random.default_rng(0)
    pose = sample_poses(SimParams(E2), rng.choice(E2.goal_rooms, 6), rng)
    cmds = rng.uniform(-100, 300, size=(steps, 6, 2))
    sim = Simulator(E2, 6, sensors=sensors, seed=seed)
    reads, poses = [sim.reset(pose)], []
    for c in cmds:
        reads.append(sim.step(c))
        poses.append(sim.state.pose.copy())
    reads.append(sim.observe())
    return np.array(reads), np.array(poses)


BASE = run(SensorParams())


def test_no_fault_is_bit_identical_to_the_default():
    for same in (SensorParams(relative_noise=0.03), SensorParams(dead=(), stuck=(), offset=())):
        reads, poses = run(same)
        np.testing.assert_array_equal(reads, BASE[0])
        np.testing.assert_array_equal(poses, BASE[1])
    assert not SensorParams().faulty


def test_faults_change_their_sensors_only():
    faulty = SensorParams(dead=(1,), stuck=((3, 0.4), (6, 1.0)), offset=((0, 0.25), (7, -0.5)))
    assert faulty.faulty
    reads, poses = run(faulty)
    ref = BASE[0]
    np.testing.assert_array_equal(poses, BASE[1])
    for i in (2, 4, 5):  # the healthy sensors read as they do with no fault, bit for bit
        np.testing.assert_array_equal(reads[..., i], ref[..., i])
    assert np.all(reads[..., 1] == 0.0) and ref[..., 1].max() > 0.1
    assert np.all(reads[..., 3] == 0.4) and np.all(reads[..., 6] == 1.0)
    np.testing.assert_array_equal(reads[..., 0], np.clip(ref[..., 0] + 0.25, 0.0, 1.0))
    np.testing.assert_array_equal(reads[..., 7], np.clip(ref[..., 7] - 0.5, 0.0, 1.0))
    # read_sensors (no noise) applies them too
    quiet = read_sensors(SimParams(E2, sensors=faulty), poses[-1])
    clean = read_sensors(SimParams(E2), poses[-1])
    np.testing.assert_array_equal(quiet[:, [2, 4, 5]], clean[:, [2, 4, 5]])
    np.testing.assert_array_equal(quiet[:, 1], 0.0)
    np.testing.assert_array_equal(quiet[:, 0], np.clip(clean[:, 0] + 0.25, 0, 1))


def test_relative_noise_sets_the_noise_level():
    quiet = read_sensors(SimParams(E2), BASE[1].reshape(-1, 3))
    zero, _ = run(SensorParams(relative_noise=0.0))
    np.testing.assert_array_equal(zero[1:-1].reshape(-1, 8), quiet)
    for level in (0.03, 0.12):
        reads, _ = run(SensorParams(relative_noise=level), steps=600)
        q = read_sensors(SimParams(E2), run(SensorParams(), steps=600)[1].reshape(-1, 3))
        r = reads[1:-1].reshape(-1, 8)
        ok = (q > 0.05) & (q < 0.5)  # far from the clipping at 0 and 1
        rel = (r[ok] - q[ok]) / q[ok]
        assert ok.sum() > 2000
        assert np.std(rel) == pytest.approx(level, rel=0.08)
        assert abs(np.mean(rel)) < 4 * level / np.sqrt(ok.sum())


def test_the_table_and_its_noise():
    t = SensorParams(relative_noise=0.2).table_array()
    np.testing.assert_array_equal(t[:, 2], 0.2)
    np.testing.assert_array_equal(t[:, :2], SensorParams().table_array()[:, :2])
    np.testing.assert_array_equal(SensorParams().table_array()[:, 2], 0.03)


@pytest.mark.parametrize(
    "fields,words",
    [
        ({"relative_noise": -0.1}, "relative_noise"),
        ({"relative_noise": float("nan")}, "relative_noise"),
        ({"dead": (8,)}, "dead: sensor 8"),
        ({"dead": (True,)}, "dead: sensor True"),
        ({"stuck": ((2, 1.5),)}, "stuck: sensor 2"),
        ({"stuck": ((2,),)}, "stuck: expected (sensor, value)"),
        ({"offset": ((0, -1.5),)}, "offset: sensor 0"),
        ({"dead": (2,), "stuck": ((2, 0.5),)}, "stuck: sensor 2 has a fault already"),
        ({"dead": (4, 4)}, "dead: sensor 4 has a fault already"),
    ],
)
def test_bad_faults_are_config_errors(fields, words):
    with pytest.raises(ConfigError, match=re.escape(f"SensorParams.{words}")):
        SensorParams(**fields)


def test_fault_fields_are_frozen_and_documented():
    from rcnav.configio import field_docs

    docs = field_docs(SensorParams)
    for name in ("relative_noise", "dead", "stuck", "offset"):
        assert len(docs[name]) > 15
    with pytest.raises(dataclasses.FrozenInstanceError):
        SensorParams().dead = (1,)  # type: ignore[misc]
