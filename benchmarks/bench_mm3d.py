"""MM3D codec throughput: decode and encode MB/s on a large synthetic model and on the
shared samples; fixed-size sections measured on their own."""

from __future__ import annotations

import tracemalloc
from pathlib import Path

from mm3d2x.mm3d.read.reader import read_mm3d
from mm3d2x.mm3d.write.writer import encode_mm3d

try:
    from synthetic import large_scene
    from timing import best_time
except ImportError:  # run as a module from the repository root
    from benchmarks.synthetic import large_scene
    from benchmarks.timing import best_time

SAMPLES = Path(__file__).resolve().parent.parent.parent / "shared" / "samples"


def _fixed_size_bytes(scene) -> int:
    v, t = scene.vertex_count, scene.triangle_count
    return 14 * v + 14 * t + 42 * t + 30 * t + 11 * int((scene.vertex_influences.joints >= 0).sum())


def main() -> None:
    print("== MM3D codec")
    scene = large_scene(triangles=200_000, joints=50, skeletal_clips=10, frames=60, frame_clips=2)
    data = encode_mm3d(scene)
    mb = len(data) / 1e6
    t_dec = best_time(lambda: read_mm3d(data), repeat=5)
    t_enc = best_time(lambda: encode_mm3d(scene), repeat=3)
    tracemalloc.start()
    read_mm3d(data)
    peak = tracemalloc.get_traced_memory()[1] / 1e6
    tracemalloc.stop()
    print(f"synthetic: {scene.triangle_count} triangles, {scene.vertex_count} vertices, "
          f"{len(scene.joints)} joints, {len(scene.skeletal_clips)} skeletal + "
          f"{len(scene.frame_clips)} frame clips, file {mb:.1f} MB")
    print(f"  decode {t_dec * 1e3:.1f} ms = {mb / t_dec:.0f} MB/s (peak traced memory {peak:.0f} MB)")
    print(f"  encode {t_enc * 1e3:.1f} ms = {mb / t_enc:.0f} MB/s")
    fixed = large_scene(triangles=200_000, joints=50, skeletal_clips=0, frame_clips=0)
    fdata = encode_mm3d(fixed)
    fmb = _fixed_size_bytes(fixed) / 1e6
    t_fixed = best_time(lambda: read_mm3d(fdata), repeat=5)
    print(f"  fixed-size sections only ({fmb:.1f} MB of records, normals section skipped): "
          f"decode {t_fixed * 1e3:.1f} ms = {len(fdata) / 1e6 / t_fixed:.0f} MB/s of file")
    if SAMPLES.is_dir():
        for path in sorted(SAMPLES.glob("*/*.mm3d")):
            if ".resave" in path.name or ".batch" in path.name:
                continue
            raw = path.read_bytes()
            t = best_time(lambda raw=raw, path=path: read_mm3d(raw, base_dir=path.parent), repeat=10)
            print(f"  {path.name:<24} {len(raw) / 1e3:8.1f} kB  decode {t * 1e3:7.2f} ms = "
                  f"{len(raw) / 1e6 / t:6.1f} MB/s")


if __name__ == "__main__":
    main()
