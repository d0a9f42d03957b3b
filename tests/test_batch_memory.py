"""Peak memory per task: the kernel's high-water mark (reset per task) catches a peak
too short for any sampling, and each task's figure is its own, not an earlier one's."""

from __future__ import annotations

from mm3d2x.batch.memory import PeakMemory, peak_since_reset, reset_peak


def _touch(size: int) -> int:
    block = bytearray(b"\x01") * size  # every page written, so resident
    return len(block)


def test_exact_peak_catches_a_brief_peak_and_is_per_task() -> None:
    assert reset_peak() and peak_since_reset() is not None
    size = 300 << 20
    with PeakMemory(interval=3600, exact=True) as big:  # no sample would see it
        _touch(size)
    with PeakMemory(interval=3600, exact=True) as small:
        _touch(1 << 20)
    assert big.peak >= size + small.peak // 2
    assert small.peak < big.peak - size // 2


def test_sampling_is_the_fallback() -> None:
    with PeakMemory(interval=0.001) as sampled:
        _touch(50 << 20)
    assert sampled.peak > 0 and sampled._thread is not None
