"""Reproducibility: same seed and settings -> the same document, whatever the workers and chunks."""

from __future__ import annotations

import numpy as np
import pytest

from montecarlo_fixtures import small_plan_doc  # noqa: F401  (session fixture)

from linksim.montecarlo import check_plan, make_settings, prepare_check, trial_workers
from linksim.montecarlo.streams import STREAM_BLOCK, SUM_BLOCK, Tally, block_ranges, generator, partial_sums

ALL = ("paper", "instantaneous", "finite", "noise-uncertainty")
# two seeding blocks, the second one partial and not a multiple of any chunk size
TRIALS = STREAM_BLOCK + 4464


@pytest.fixture(scope="module")
def reference(small_plan_doc):
    return check_plan(small_plan_doc, make_settings(trials=TRIALS, wardens=ALL, finite_samples=(2,), seed=9))


@pytest.mark.timeout(120)
@pytest.mark.parametrize("workers,chunk", [(1, 1 << 10), (2, 1 << 13), (2, 1 << 16)])
def test_identical_document_for_any_workers_and_chunk_size(small_plan_doc, reference, workers, chunk, monkeypatch):
    monkeypatch.setattr(trial_workers, "PARALLEL_MIN_SAMPLES", 0)  # two workers do start, however small the check
    out = check_plan(small_plan_doc, make_settings(trials=TRIALS, wardens=ALL, finite_samples=(2,), seed=9,
                                                   workers=workers, chunk_size=chunk))
    assert out == reference


def test_small_work_runs_in_this_process_and_large_work_in_workers(small_plan_doc, monkeypatch):
    jobs = prepare_check(small_plan_doc, make_settings(trials=1000)).jobs.jobs  # four jobs of ten slots x 1000 trials
    alone = trial_workers.run_jobs(jobs, seed=1, chunk=1 << 13, workers=1)
    started = []

    def no_pool(workers, start="fork"):
        started.append(workers)
        raise RuntimeError("a pool was started")

    monkeypatch.setattr("foundation.processes.worker_pool", no_pool)
    small = trial_workers.run_jobs(jobs, seed=1, chunk=1 << 13, workers=2)  # far below the threshold
    assert [{k: v.tolist() for k, v in t.counts.items()} for t in small] == \
        [{k: v.tolist() for k, v in t.counts.items()} for t in alone]
    assert started == []
    monkeypatch.setattr(trial_workers, "PARALLEL_MIN_SAMPLES", 1000)  # negative control: now it is worth a pool
    with pytest.raises(RuntimeError, match="a pool was started"):
        trial_workers.run_jobs(jobs, seed=1, chunk=1 << 13, workers=2)
    assert started == [2]


def test_another_seed_gives_other_draws(small_plan_doc, reference):
    out = check_plan(small_plan_doc, make_settings(trials=TRIALS, wardens=ALL, finite_samples=(2,), seed=10))
    a = [s["misses"] for s in reference["checks"][0]["slots"]]
    b = [s["misses"] for s in out["checks"][0]["slots"]]
    assert a != b
    assert out["plan"] == reference["plan"]


def test_generators_are_split_invariant_and_independent():
    g1, g2 = generator(1, 7, 0, 1, 0), generator(1, 7, 0, 1, 0)
    whole = g1.standard_exponential(5000)
    parts = np.concatenate([g2.standard_exponential(n) for n in (1024, 2048, 1928)])
    assert np.array_equal(whole, parts)
    other = generator(1, 7, 0, 2, 0).standard_exponential(5000)  # another stream
    assert abs(np.corrcoef(whole, other)[0, 1]) < 0.05 and not np.array_equal(whole, other)


def test_tally_merge_is_order_free():
    rng = np.random.default_rng(0)
    parts = []
    for i in range(5):
        t = Tally(2)
        x = rng.random(3000) * 1e6
        t.count("k", 0, i)
        t.add("s", 1, x)
        t.minimum("m", 0, x, 3000 * i, np.stack([x, x], axis=1))
        parts.append(t)
    forward, backward = Tally(2), Tally(2)
    for t in parts:
        forward.merge(t)
    for t in reversed(parts):
        backward.merge(t)
    assert forward.total("s")[1] == backward.total("s")[1]
    assert np.array_equal(forward.get_count("k"), backward.get_count("k"))
    assert forward.minima["m"]["index"][0] == backward.minima["m"]["index"][0]


def test_partial_sums_and_blocks():
    x = np.arange(2500, dtype=float)
    p = partial_sums(x)
    assert len(p) == 3 and p[0] == x[:SUM_BLOCK].sum() and p.sum() == x.sum()
    assert block_ranges(2 * STREAM_BLOCK + 5) == [(0, STREAM_BLOCK), (STREAM_BLOCK, STREAM_BLOCK), (2 * STREAM_BLOCK, 5)]


def test_exact_accumulation_is_exact_in_any_order():
    import math
    import random

    from linksim.montecarlo.streams import exact_add

    rnd = random.Random(1)
    xs = [rnd.uniform(-1, 1) * 10.0 ** rnd.randint(-20, 20) for _ in range(5000)]
    forward, backward = [], []
    for x in xs:
        exact_add(forward, x)
    for x in reversed(xs):
        exact_add(backward, x)
    assert math.fsum(forward) == math.fsum(backward) == math.fsum(xs)
    assert len(forward) < 40  # a few partials, not one per addend
    assert sum(xs) != math.fsum(xs)  # negative control: naive summation is order-dependent here
