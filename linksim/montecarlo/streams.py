"""Reproducible random streams and order-free accumulation.

Why the result does not depend on workers or chunk size:

- Trials are grouped in seeding blocks of ``STREAM_BLOCK`` trials. Every (campaign, block,
  stream, variate) has its own PCG64 generator from ``SeedSequence(seed, spawn_key=...)``, so a
  block's draws are the same whichever process runs it, and since each variate has its own
  generator, drawing a block in chunks of any size gives the same numbers.
- Counts are integers. Float sums are kept as partial sums over fixed sub-blocks of
  ``SUM_BLOCK`` trials and added at the end with ``math.fsum`` (exactly rounded, so the order of
  the partials does not matter). Minima keep the first trial index on ties.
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


def campaign_key(name: str) -> int:
    """A stable 32-bit integer for a campaign name (adding campaigns never shifts the others)."""
    return int.from_bytes(hashlib.sha256(name.encode()).digest()[:4], "big")


def generator(seed: int, key: int, block: int, stream: int, variate: int) -> np.random.Generator:
    """The PCG64 generator of one variate in one stream of one seeding block of a campaign.

    ``stream`` is :data:`SHARED` for per-trial draws, 1 + slot index for per-slot draws.
    """
    seq = np.random.SeedSequence(seed, spawn_key=(key, block, stream, variate))
    return np.random.Generator(np.random.PCG64(seq))


def block_ranges(trials: int) -> list[tuple[int, int]]:
    """(first trial, trial count) of each seeding block of a campaign."""
    return [(start, min(STREAM_BLOCK, trials - start)) for start in range(0, trials, STREAM_BLOCK)]


def partial_sums(x: np.ndarray) -> np.ndarray:
    """Sums of ``x`` over consecutive sub-blocks of SUM_BLOCK samples (the last may be short)."""
    full = len(x) // SUM_BLOCK
    head = x[:full * SUM_BLOCK].reshape(full, SUM_BLOCK).sum(axis=1)
    if full * SUM_BLOCK == len(x):
        return head
    return np.append(head, x[full * SUM_BLOCK:].sum())


@dataclass
class Tally:
    """Per-slot accumulators of a campaign: integer counts, exact float sums, minima with witnesses.

    ``slots`` rows; sums are lists of partial-sum arrays per row, combined by :meth:`total`.
    """

    slots: int
    counts: dict[str, np.ndarray] = field(default_factory=dict)
    sums: dict[str, list[list[np.ndarray]]] = field(default_factory=dict)
    minima: dict[str, dict[str, np.ndarray]] = field(default_factory=dict)

    def count(self, name: str, row: int, value: int) -> None:
        arr = self.counts.setdefault(name, np.zeros(self.slots, dtype=np.int64))
        arr[row] += int(value)

    def add(self, name: str, row: int, x: np.ndarray) -> None:
        rows = self.sums.setdefault(name, [[] for _ in range(self.slots)])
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
        """Fold ``other`` into this tally (any order gives the same result)."""
        for name, arr in other.counts.items():
            self.counts.setdefault(name, np.zeros(self.slots, dtype=np.int64))
            self.counts[name] += arr
        for name, rows in other.sums.items():
            mine = self.sums.setdefault(name, [[] for _ in range(self.slots)])
            for r in range(self.slots):
                mine[r].extend(rows[r])
        for name, m in other.minima.items():
            for r in range(self.slots):
                if m["index"][r] >= 0:
                    self._keep(name, r, float(m["value"][r]), int(m["index"][r]), m["witness"][r])
        return self

    def compact(self) -> "Tally":
        """Join each row's partial-sum arrays into one (fewer objects to pickle; same totals)."""
        for rows in self.sums.values():
            for r in range(self.slots):
                if len(rows[r]) > 1:
                    rows[r] = [np.concatenate(rows[r])]
        return self

    def total(self, name: str) -> np.ndarray:
        """Exactly rounded sum per row of every sample added under ``name``."""
        rows = self.sums.get(name)
        if rows is None:
            return np.zeros(self.slots)
        return np.array([math.fsum(np.concatenate(r)) if r else 0.0 for r in rows])

    def get_count(self, name: str) -> np.ndarray:
        return self.counts.get(name, np.zeros(self.slots, dtype=np.int64))
