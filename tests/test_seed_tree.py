"""Named seed trees: a child depends on its root and path only; names give independent streams."""

from __future__ import annotations

import numpy as np
import pytest

from rcnav.errors import ConfigError
from rcnav.seeds import SeedTree, as_sequence


def test_a_child_depends_only_on_root_and_path():
    a = SeedTree(5).child("train", "localization")
    b = SeedTree(5).child("train").child("localization")
    # drawing other children first changes nothing
    SeedTree(5).child("train", "navigation").generator().random(10)
    assert a == b and hash(a) == hash(b)
    assert np.array_equal(a.generator().random(8), b.generator().random(8))
    assert a.integer() == b.integer()


def test_different_names_roots_and_rounds_differ():
    tree = SeedTree(5)
    nodes = [
        tree.child("train", "localization"),
        tree.child("train", "navigation"),
        tree.child("train", "round", 0),
        tree.child("train", "round", 1),
        SeedTree(6).child("train", "localization"),
        tree,
    ]
    ints = {n.integer() for n in nodes}
    draws = {tuple(n.generator().integers(0, 2**62, 4)) for n in nodes}
    assert len(ints) == len(nodes) and len(draws) == len(nodes)


def test_sequence_is_numpy_spawn_key_of_the_names():
    node = SeedTree(3).child("drive", 2)
    ss = node.sequence()
    assert ss.entropy == 3 and len(ss.spawn_key) == 2 and ss.spawn_key[1] == 2
    assert as_sequence(node).spawn_key == ss.spawn_key
    assert as_sequence(7).entropy == 7 and as_sequence(ss) is ss
    assert repr(node) == "3/drive/2" and SeedTree.of(node) is node and SeedTree.of(3) == SeedTree(3)


@pytest.mark.parametrize("bad", [-1, True, 1.5, "3"])
def test_bad_roots_are_refused(bad):
    with pytest.raises(ConfigError, match="seed"):
        SeedTree(bad)


@pytest.mark.parametrize("bad", [-1, 2**32, 1.0, None, False])
def test_bad_names_are_refused(bad):
    with pytest.raises(ConfigError, match="seed tree"):
        SeedTree(0).child(bad)
