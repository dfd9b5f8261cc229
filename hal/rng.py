"""Seeded random numbers, one independent stream per named consumer.

A consumer asks the factory for its own stream by a stable name (``"world.array.v1"``),
so adding a consumer never shifts the numbers another consumer sees, and the same
seed gives the same run byte for byte.
"""

from __future__ import annotations

import random
import zlib

import numpy as np


class Rng:
    """One random stream. Scalar draws use ``random.Random`` (several times faster than
    numpy for one number at a time); ``numpy`` gives a Generator for vector draws."""

    __slots__ = ("_py", "name", "numpy")

    def __init__(self, seed: int, name: str) -> None:
        self.name = name
        mixed = (int(seed) & 0xFFFFFFFF) << 32 | zlib.crc32(name.encode("utf-8"))
        self._py = random.Random(mixed)
        self.numpy = np.random.default_rng(np.random.SeedSequence([int(seed) & 0xFFFFFFFF, zlib.crc32(name.encode())]))

    def normal(self, mean: float = 0.0, std: float = 1.0) -> float:
        return self._py.gauss(mean, std)

    def uniform(self, low: float = 0.0, high: float = 1.0) -> float:
        return self._py.uniform(low, high)

    def random(self) -> float:
        """Uniform on [0, 1)."""
        return self._py.random()

    def bernoulli(self, p: float) -> bool:
        return self._py.random() < p

    def integers(self, low: int, high: int) -> int:
        """Integer in [low, high)."""
        return self._py.randrange(low, high)

    def bytes(self, n: int) -> bytes:
        return bytes(self._py.getrandbits(8) for _ in range(n))


class RngFactory:
    """Hands out independent named streams derived from one seed."""

    def __init__(self, seed: int) -> None:
        self.seed = int(seed)
        self._issued: dict[str, Rng] = {}

    def stream(self, name: str) -> Rng:
        if name in self._issued:
            raise ValueError(f"random stream {name!r} was already issued; every consumer needs its own name")
        rng = Rng(self.seed, name)
        self._issued[name] = rng
        return rng
