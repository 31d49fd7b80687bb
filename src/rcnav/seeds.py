"""Named seed trees: every random stream of a run is a named child of the run's one integer seed.

`SeedTree(seed).child("train", "localization")` is the stream of the localization recording of
seed `seed`; `.generator()` gives its `numpy.random.Generator`, `.sequence()` the
`numpy.random.SeedSequence` (entropy `seed`, spawn key one 32-bit word a name: a string's
BLAKE2b digest, an integer as itself) and `.integer()` a 32-bit integer seed for APIs that take
one. Children of different names are independent streams, and a child depends only on the root
seed and its path, not on which other children were drawn or in what order, nor on the number of
worker processes.
"""

from __future__ import annotations

import hashlib

import numpy as np

from rcnav.errors import ConfigError

Name = str | int


def _word(name: Name) -> int:
    """One spawn-key word (< 2**32) of a path name."""
    if isinstance(name, str):
        return int.from_bytes(hashlib.blake2b(name.encode(), digest_size=4).digest(), "little")
    if isinstance(name, int | np.integer) and not isinstance(name, bool) and 0 <= name < 2**32:
        return int(name)
    raise ConfigError(
        f"seed tree: a name must be a string or an integer in [0, 2**32), got {name!r}"
    )


class SeedTree:
    """A node of a named seed tree: the root seed and the path of names from the root."""

    __slots__ = ("path", "root")

    def __init__(self, seed: int, path: tuple[Name, ...] = ()):
        if isinstance(seed, bool) or not isinstance(seed, int | np.integer) or seed < 0:
            raise ConfigError(f"seed: must be an integer >= 0, got {seed!r}")
        for name in path:
            _word(name)
        self.root, self.path = int(seed), tuple(path)

    @classmethod
    def of(cls, seed: int | SeedTree) -> SeedTree:
        """`seed` itself if it is a tree, else the root of `seed`."""
        return seed if isinstance(seed, SeedTree) else cls(seed)

    def child(self, *names: Name) -> SeedTree:
        """The node `names` below this one."""
        return SeedTree(self.root, self.path + names)

    def sequence(self) -> np.random.SeedSequence:
        """This node's `SeedSequence`."""
        return np.random.SeedSequence(self.root, spawn_key=tuple(_word(n) for n in self.path))

    def generator(self) -> np.random.Generator:
        """A fresh generator of this node's stream."""
        return np.random.default_rng(self.sequence())

    def integer(self) -> int:
        """A 32-bit integer seed drawn from this node (for APIs that take an int)."""
        return int(self.sequence().generate_state(1)[0])

    def __repr__(self) -> str:
        return "/".join([str(self.root), *map(str, self.path)])

    def __eq__(self, other: object) -> bool:
        return isinstance(other, SeedTree) and (self.root, self.path) == (other.root, other.path)

    def __hash__(self) -> int:
        return hash((self.root, self.path))


def as_sequence(seed: int | SeedTree | np.random.SeedSequence) -> np.random.SeedSequence:
    """The `SeedSequence` of an integer seed, a tree node or a sequence."""
    if isinstance(seed, np.random.SeedSequence):
        return seed
    if isinstance(seed, SeedTree):
        return seed.sequence()
    return np.random.SeedSequence(seed)


__all__ = ["SeedTree", "as_sequence"]
