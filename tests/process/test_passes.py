"""The process stage's record read in passes (pipeline.process.passes) against the whole-record
reader and choose_span: gaps on a chunk boundary and inside chunks, with and without the cache."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from support.imu_archive import write_imu_archive
from support.oracles import choose_span

from pipeline.archive.reader import ArchiveReader, read_imu_record
from pipeline.core.errors import PipelineError
from pipeline.nav.blocks import collect
from pipeline.process.passes import ArchiveRecord, SpanRecord, plan_span
from pipeline.sim.config import SimConfig
from pipeline.sim.record import simulate_record


def _write(path: Path, rec, keep: np.ndarray) -> Path:
    return write_imu_archive(path, rec, keep)


@pytest.fixture(scope="module")
def sim():
    rec, _ = simulate_record(SimConfig(duration_s=30.0, seed=5))
    return rec


@pytest.fixture(scope="module")
def per_chunk(sim, tmp_path_factory) -> int:
    path = _write(tmp_path_factory.mktemp("c") / "whole.mcap", sim, np.ones(len(sim), bool))
    sizes = [len(b["log_time_ns"]) for b in ArchiveReader(path).iter_imu()]
    assert len(sizes) > 10
    return sizes[0]


def _lost(per_chunk: int) -> list[int]:
    # A gap exactly on the second chunk boundary (the first sample of chunk 2 lost), one of
    # three samples inside a chunk, and a long one (150 samples, more than --max-fill-s 1).
    c = 2 * per_chunk
    return [c, 1000, 1001, 1002, *range(2000, 2150)]


@pytest.mark.parametrize("policy", ["fill", "span"])
@pytest.mark.parametrize("cache_bytes", [0, 56 * 700, 1 << 30])
@pytest.mark.parametrize("spill", [False, True])
def test_span_record_is_choose_span_of_the_whole_record(sim, per_chunk, tmp_path, policy,
                                                         cache_bytes, spill) -> None:
    keep = np.ones(len(sim), bool)
    keep[_lost(per_chunk)] = False
    path = _write(tmp_path / "gaps.mcap", sim, keep)
    full, _ = read_imu_record(path)
    want, want_span = choose_span(full, policy, 1.0)
    arch = ArchiveRecord(path, cache_bytes=cache_bytes,
                         spill_dir=tmp_path if spill else None)
    # none, part or all of the record cached; past the cache the samples come from the spill
    # or, without one, from the archive
    n = arch.n_samples
    cached = {0: 0, 1 << 30: n}.get(cache_bytes)
    if cached is None:
        assert 0 < arch.cached_samples < n
    else:
        assert arch.cached_samples == cached
    assert arch.spilled_samples == (n - arch.cached_samples if spill else 0)
    plan, span = plan_span(arch, policy, 1.0)
    assert (span.first, span.end, span.filled_samples, span.notes) == (
        want_span.first, want_span.end, want_span.filled_samples, want_span.notes)
    src = SpanRecord(arch, plan)
    assert src.n_samples == len(want) and src.period_s == full.period_s
    dth, dv = collect(src)
    np.testing.assert_array_equal(dth, want.dtheta_rad)
    np.testing.assert_array_equal(dv, want.dv_mps)
    temp = np.concatenate([t for _, t in src.thermal_blocks()])
    np.testing.assert_array_equal(temp, want.temperature_c)
    # windows starting and ending anywhere (inside filled samples too) are the same slices
    n = src.n_samples
    for a, b in [(0, 1), (990, 1010), (2 * per_chunk - 3, 2 * per_chunk + 2), (n - 5, n),
                 (1001, 1002), (0, n)]:
        if b <= n:
            got = collect(src, a, b)
            np.testing.assert_array_equal(got[0], want.dtheta_rad[a:b])
            assert src.time_at(a) == want.time_s[a]
    # the per-second sums of the scan are those of the whole raw record
    k = len(full) // 100
    np.testing.assert_array_equal(arch.second_sums[0],
                                  full.dtheta_rad[:k * 100].reshape(k, 100, 3).sum(axis=1))


def test_refused_and_backwards_gaps_say_what_choose_span_says(sim, per_chunk, tmp_path) -> None:
    keep = np.ones(len(sim), bool)
    keep[_lost(per_chunk)] = False
    path = _write(tmp_path / "gaps.mcap", sim, keep)
    full, _ = read_imu_record(path)
    with pytest.raises(PipelineError) as want:
        choose_span(full, "refuse", 1.0)
    with pytest.raises(PipelineError) as got:
        plan_span(ArchiveRecord(path, cache_bytes=0), "refuse", 1.0)
    assert str(got.value) == str(want.value)


def test_spill_has_no_name_falls_back_and_goes_with_the_cache(sim, tmp_path) -> None:
    path = _write(tmp_path / "whole.mcap", sim, np.ones(len(sim), bool))
    spill_dir = tmp_path / "spill"
    spill_dir.mkdir()
    arch = ArchiveRecord(path, cache_bytes=0, spill_dir=spill_dir)
    assert arch.spilled_samples == arch.n_samples == len(sim)
    assert list(spill_dir.iterdir()) == []  # nameless: nothing to leave behind on a crash
    want = np.concatenate([d for d, _ in arch.blocks()])
    arch.drop_cache()
    assert arch.spilled_samples == 0
    np.testing.assert_array_equal(np.concatenate([d for d, _ in arch.blocks()]), want)
    # with the whole record cached no spill file is made
    assert ArchiveRecord(path, spill_dir=spill_dir)._spill is None
    # a directory that cannot take it: the passes read the archive, with the same samples
    missing = ArchiveRecord(path, cache_bytes=0, spill_dir=tmp_path / "no-such-dir")
    assert missing.spilled_samples == 0
    np.testing.assert_array_equal(np.concatenate([d for d, _ in missing.blocks()]), want)
