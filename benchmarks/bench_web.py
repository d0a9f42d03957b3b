"""Web delivery sizes: every sample as a plain .glb and with each of --quantize,
--compress draco, --compress meshopt and --quantize --compress meshopt (bytes, ratio
to plain, write time), and faerie.usdc with and without frame-clip normals.

Goals, from the issue that asked for these options: faerie.glb (198 morph targets)
back under its 0.98 MB of before the morph targets grew it to 2.2 MB; faerie.usdc
well under its 5.6 MB without frame normals.
"""

from __future__ import annotations

import sys
import tempfile
import time
from pathlib import Path

MODES: dict[str, dict[str, object]] = {
    "plain": {},
    "quantize": {"quantize": True},
    "draco": {"compress": "draco"},
    "meshopt": {"compress": "meshopt"},
    "quantize+meshopt": {"quantize": True, "compress": "meshopt"},
}
#: Goal for the smallest faerie.glb, bytes.
FAERIE_GLB_GOAL = 980_000
#: Goal for faerie.usdc without frame normals, bytes (a third of 5.6 MB).
FAERIE_USDC_GOAL = 1_900_000


def _convert(src: Path, dst: Path, **options: object) -> tuple[int, float]:
    import mm3d2x

    t0 = time.perf_counter()
    mm3d2x.convert(src, dst, **options)
    return dst.stat().st_size, time.perf_counter() - t0


def sizes(folder: Path) -> dict[str, dict[str, int]]:
    """{sample: {mode: bytes}} for every shared sample, printing a table as it goes."""
    sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "tests"))
    from conftest import SAMPLE_FILES, SHARED_SAMPLES

    table: dict[str, dict[str, int]] = {}
    print("  sample                  " + "".join(f"{m:>18}" for m in MODES))
    for name, file in sorted(SAMPLE_FILES.items()):
        src = SHARED_SAMPLES / name / file
        if not src.is_file():
            print(f"  {name}: sample missing")
            continue
        row: dict[str, int] = {}
        cells = []
        for mode, options in MODES.items():
            try:
                size, _seconds = _convert(src, folder / f"{name}.{mode}.glb", **options)
            except Exception as exc:  # a missing extra: report, keep going
                cells.append(f"{type(exc).__name__:>18}")
                continue
            row[mode] = size
            ratio = size / row["plain"] if "plain" in row else 1.0
            cells.append(f"{size / 1e3:8.0f} kB {ratio:4.2f}x")
        table[name] = row
        print(f"  {name:<24}" + "".join(f"{c:>18}" for c in cells))
    return table


def main() -> None:
    print("== web delivery sizes (kB and ratio to the plain .glb)")
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        table = sizes(folder)
        faerie = table.get("md2_faerie", {})
        if faerie:
            best = min(faerie.values())
            verdict = "met" if best <= FAERIE_GLB_GOAL else "missed"
            print(f"  faerie.glb smallest {best / 1e6:.2f} MB (goal ≤ "
                  f"{FAERIE_GLB_GOAL / 1e6:.2f} MB: {verdict})")
        sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "tests"))
        from conftest import SHARED_SAMPLES

        src = SHARED_SAMPLES / "md2_faerie" / "faerie.mm3d"
        if src.is_file():
            full, t_full = _convert(src, folder / "faerie.usdc")
            small, t_small = _convert(src, folder / "faerie.nonormals.usdc",
                                      usd_frame_normals=False)
            verdict = "met" if small <= FAERIE_USDC_GOAL else "missed"
            print(f"  faerie.usdc: {full / 1e6:.2f} MB with frame normals ({t_full:.1f} s), "
                  f"{small / 1e6:.2f} MB without ({t_small:.1f} s; goal ≤ "
                  f"{FAERIE_USDC_GOAL / 1e6:.1f} MB: {verdict})")


if __name__ == "__main__":
    main()
