"""Shared fixtures and a modest hypothesis profile for the rcnav tests."""

from __future__ import annotations

import os

# One BLAS thread: the suite runs on 2 cores, where spinning BLAS threads only slow it down.
for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import pytest  # noqa: E402
from hypothesis import HealthCheck, settings  # noqa: E402

from rcnav.env.world import builtin_world_path, load_world  # noqa: E402

settings.register_profile(
    "rcnav",
    deadline=None,
    max_examples=25,
    suppress_health_check=(HealthCheck.too_slow,),
    print_blob=True,
)
settings.load_profile("rcnav")

#: A small valid world: a 100 x 50 box split at x = 50 by a wall with a 30 cm doorway.
TWO_ROOM_TOML = """\
name = "two"
size = [100.0, 50.0]

[[walls]]
points = [[50.0, 0.0], [50.0, 10.0]]
[[walls]]
points = [[50.0, 40.0], [50.0, 50.0]]

[[rooms]]
id = 1
polygon = [[0.0, 0.0], [50.0, 0.0], [50.0, 50.0], [0.0, 50.0]]
goal = true
[[rooms]]
id = 2
polygon = [[50.0, 0.0], [100.0, 0.0], [100.0, 50.0], [50.0, 50.0]]
goal = true

[[doors]]
rooms = [1, 2]
center = [50.0, 25.0]
"""


@pytest.fixture(scope="session")
def e1():
    return load_world("e1")


@pytest.fixture(scope="session")
def e2():
    return load_world("e2")


@pytest.fixture(scope="session")
def e1_text() -> str:
    return builtin_world_path("e1").read_text()


@pytest.fixture(scope="session")
def two_room_text() -> str:
    return TWO_ROOM_TOML


@pytest.fixture(scope="session")
def tiny_model_dir(tmp_path_factory, e1):
    """A directory holding a tiny trained E1 model (model.npz + model.json); copy before editing."""
    import dataclasses

    from rcnav.rchc.config import HierarchyConfig
    from rcnav.rchc.model import RCHC
    from rcnav.teacher.recording import record

    h = HierarchyConfig()
    h = dataclasses.replace(
        h,
        loc=dataclasses.replace(h.loc, n_units=40),
        nav=dataclasses.replace(h.nav, n_units=20),
        memory=dataclasses.replace(h.memory, n_units=20),
    )
    data = record(e1, 2000, n_robots=4, seed=1)
    model = RCHC.create(e1, h)
    model.fit_localization([data])
    model.fit_navigation([data])
    out = tmp_path_factory.mktemp("tiny_model")
    model.save(out / "model.npz")
    return out
