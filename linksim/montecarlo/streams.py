"""Reproducible random streams and order-free accumulation.

Why the result does not depend on workers or chunk size:

- Trials are grouped in seeding blocks of ``STREAM_BLOCK`` trials. Every (job, block,
  stream, variate) has its own PCG64 generator from ``SeedSequence(seed, spawn_key=...)``, so a
  block's draws are the same whichever process runs it, and since each variate has its own
  generator, drawing a block in chunks of any size gives the same numbers.
- Counts are integers. Float sums are partial sums over fixed sub-blocks of ``SUM_BLOCK``
  trials; a block's sub-block sums are added with ``math.fsum`` (correctly rounded, so the chunk
  size does not matter), and block sums are accumulated *exactly* as Shewchuk's non-overlapping
  partials (so the order in which workers finish does not matter, and memory stays a few floats
  per accumulator). Minima keep the first trial index on ties.
"""

from __future__ import annotations

import hashlib
import math
from dataclasses import dataclass, field

import numpy as np

#: Trials per seeding block (the unit of work handed to a worker).
STREAM_BLOCK = 1 << 16
#: Trials per partial sum; chunk sizes are multiples of it.
SUM_BLOCK = 1 << 10
#: Stream index of draws shared by every slot of a trial (e.g. a warden's true position).
SHARED = 0


def job_key(name: str) -> int:
    """A stable 32-bit integer for a job name (adding jobs never shifts the others)."""
    return int.from_bytes(hashlib.sha256(name.encode()).digest()[:4], "big")


def generator(seed: int, key: int, block: int, stream: int, variate: int) -> np.random.Generator:
    """The PCG64 generator of one variate in one stream of one seeding block of a job.

    ``stream`` is :data:`SHARED` for per-trial draws, 1 + slot index for per-slot draws.
    """
    seq = np.random.SeedSequence(seed, spawn_key=(key, block, stream, variate))
    return np.random.Generator(np.random.PCG64(seq))


def block_ranges(trials: int) -> list[tuple[int, int]]:
    """(first trial, trial count) of each seeding block of a job."""
    return [(start, min(STREAM_BLOCK, trials - start)) for start in range(0, trials, STREAM_BLOCK)]


def partial_sums(x: np.ndarray) -> np.ndarray:
    """Sums of ``x`` over consecutive sub-blocks of SUM_BLOCK samples (the last may be short)."""
    full = len(x) // SUM_BLOCK
    head = x[:full * SUM_BLOCK].reshape(full, SUM_BLOCK).sum(axis=1)
    if full * SUM_BLOCK == len(x):
        return head
    return np.append(head, x[full * SUM_BLOCK:].sum())


def exact_add(partials: list[float], x: float) -> None:
    """Add ``x`` to the exact sum represented by ``partials`` (non-overlapping floats, in place).

    Shewchuk's error-free accumulation (1997; the algorithm behind ``math.fsum``): afterwards
    the partials sum exactly to the old sum plus ``x``, whatever the order of the additions.
    """
    i = 0
    for y in partials:
        if abs(x) < abs(y):
            x, y = y, x
        hi = x + y
        lo = y - (hi - x)
        if lo:
            partials[i] = lo
            i += 1
        x = hi
    partials[i:] = [x]


@dataclass
class Tally:
    """Per-slot accumulators of a job: integer counts, float sums, minima with witnesses.

    ``slots`` rows. Within a block, sums collect sub-block partial sums (``pending``);
    :meth:`compact` closes the block: its correctly rounded sum joins the exact accumulator
    (``sums``, Shewchuk partials per row). Memory does not grow with the number of blocks.
    """

    slots: int
    counts: dict[str, np.ndarray] = field(default_factory=dict)
    sums: dict[str, list[list[float]]] = field(default_factory=dict)
    pending: dict[str, list[list[np.ndarray]]] = field(default_factory=dict)
    minima: dict[str, dict[str, np.ndarray]] = field(default_factory=dict)

    def count(self, name: str, row: int, value: int) -> None:
        arr = self.counts.get(name)
        if arr is None:  # not setdefault: its default would be built on every call
            arr = self.counts[name] = np.zeros(self.slots, dtype=np.int64)
        arr[row] += int(value)

    def add(self, name: str, row: int, x: np.ndarray) -> None:
        """Add the samples ``x`` (one chunk of one block) to the sum ``name`` of ``row``."""
        rows = self.pending.get(name)
        if rows is None:
            rows = self.pending[name] = [[] for _ in range(self.slots)]
        rows[row].append(partial_sums(x))

    def minimum(self, name: str, row: int, x: np.ndarray, first_trial: int, witness: np.ndarray) -> None:
        """Keep the smallest value of ``x`` in ``row``, its global trial index and ``witness[i]``."""
        i = int(np.argmin(x))
        self._keep(name, row, float(x[i]), first_trial + i, np.asarray(witness[i], dtype=float))

    def _keep(self, name, row, value, index, witness):
        m = self.minima.get(name)
        if m is None:
            m = self.minima[name] = {
                "value": np.full(self.slots, np.inf), "index": np.full(self.slots, -1, dtype=np.int64),
                "witness": np.full((self.slots,) + np.shape(witness), np.nan)}
        old_v, old_i = m["value"][row], m["index"][row]
        if value < old_v or (value == old_v and (old_i < 0 or index < old_i)):
            m["value"][row], m["index"][row], m["witness"][row] = value, index, witness

    def merge(self, other: "Tally") -> "Tally":
        """Fold ``other`` (one or more closed blocks) into this tally; any order gives the same result."""
        other.compact()
        for name, arr in other.counts.items():
            self.counts.setdefault(name, np.zeros(self.slots, dtype=np.int64))
            self.counts[name] += arr
        for name, rows in other.sums.items():
            mine = self.sums.setdefault(name, [[] for _ in range(self.slots)])
            for r in range(self.slots):
                for x in rows[r]:
                    exact_add(mine[r], x)
        for name, m in other.minima.items():
            for r in range(self.slots):
                if m["index"][r] >= 0:
                    self._keep(name, r, float(m["value"][r]), int(m["index"][r]), m["witness"][r])
        return self

    def compact(self) -> "Tally":
        """Close the current block: add each row's block sum (fsum of its sub-block sums) exactly."""
        for name, rows in self.pending.items():
            exact = self.sums.setdefault(name, [[] for _ in range(self.slots)])
            for r in range(self.slots):
                if rows[r]:
                    exact_add(exact[r], math.fsum(np.concatenate(rows[r])))
        self.pending = {}
        return self

    def total(self, name: str) -> np.ndarray:
        """The sum per row of every sample added under ``name``."""
        self.compact()
        rows = self.sums.get(name)
        if rows is None:
            return np.zeros(self.slots)
        return np.array([math.fsum(r) for r in rows])

    def get_count(self, name: str) -> np.ndarray:
        return self.counts.get(name, np.zeros(self.slots, dtype=np.int64))
