"""Animation evaluator throughput on a synthetic rig: poses/s, whole-clip joint bake
time, skinned vertices/s (200 joints, 100k vertices × 4 influences, 1,000 frames)."""

from __future__ import annotations

import numpy as np
from timing import best_time

from mm3d2x import anim
from mm3d2x.scene import Influences, Joint, JointKeys, KeyTrack, Scene, SkeletalClip, SourceInfo

JOINTS = 200
VERTICES = 100_000
FRAMES = 1_000
KEY_EVERY = 10


def synthetic_rig(seed: int = 7) -> tuple[Scene, SkeletalClip]:
    """A random joint tree, vertices with four influences each, and one clip keying
    rotation and translation of every joint every ``KEY_EVERY`` frames."""
    rng = np.random.default_rng(seed)
    scene = Scene(name="bench", source=SourceInfo(format="mm3d", version="1.7"))
    for j in range(JOINTS):
        parent = -1 if j == 0 else int(rng.integers(max(0, j - 8), j))
        scene.joints.append(Joint(f"j{j}", parent, rotation=rng.uniform(-0.3, 0.3, 3),
                                  translation=rng.uniform(-1.0, 1.0, 3)))
    scene.positions = rng.uniform(-10.0, 10.0, (VERTICES, 3))
    inf = Influences.empty(VERTICES)
    inf.joints[:] = rng.integers(0, JOINTS, (VERTICES, 4))
    inf.weights[:] = rng.uniform(0.05, 1.0, (VERTICES, 4))
    scene.vertex_influences = inf
    frames = np.arange(0, FRAMES, KEY_EVERY, dtype=np.int64)
    keys = {j: JointKeys(rotation=KeyTrack(frames, rng.uniform(-0.8, 0.8, (frames.size, 3))),
                         translation=KeyTrack(frames, rng.uniform(-0.2, 0.2, (frames.size, 3))))
            for j in range(JOINTS)}
    clip = SkeletalClip("bench", fps=30.0, frame_count=FRAMES, loop=True, keys=keys)
    scene.skeletal_clips = [clip]
    return scene, clip


def main() -> None:
    print("== animation evaluator")
    scene, clip = synthetic_rig()
    print(f"rig: {JOINTS} joints, {VERTICES} vertices × 4 influences, {FRAMES} frames, "
          f"keys every {KEY_EVERY} frames on every joint")
    times = np.arange(FRAMES) / clip.fps

    t_all = best_time(lambda: anim.skeletal_world_matrices(scene, clip, times))
    print(f"  world poses, all {FRAMES} frames in one call: {t_all * 1e3:.0f} ms = "
          f"{FRAMES / t_all:,.0f} poses/s")
    t_one = best_time(lambda: anim.skeletal_world_matrices(scene, clip, times[:1]), repeat=10)
    print(f"  one pose per call: {t_one * 1e3:.2f} ms = {1 / t_one:,.0f} poses/s")

    t_bake = best_time(lambda: anim.bake_skeletal(scene, clip, subframe_tolerance=None))
    flag = "ok" if t_bake < 2.0 else "SLOWER THAN TARGET"
    print(f"  dense joint bake of all frames: {t_bake:.2f} s (target < 2 s: {flag})")
    t_refined = best_time(lambda: anim.bake_skeletal(scene, clip), repeat=1)
    n_refined = anim.bake_skeletal(scene, clip).times.size
    print(f"  dense bake with sub-frame samples (default, {anim.SUBFRAME_TOLERANCE:g} × "
          f"diagonal between frames): {t_refined:.2f} s, {n_refined} samples of "
          f"{clip.frame_count + 1} frames")
    t_sparse = best_time(lambda: anim.bake_skeletal(scene, clip, sparse=True), repeat=1)
    n_sparse = anim.bake_skeletal(scene, clip, sparse=True).times.size
    print(f"  sparse joint bake (tolerance 1e-5 × diagonal): {t_sparse:.2f} s, "
          f"{n_sparse} samples of {FRAMES + 1}")

    world = anim.skeletal_world_matrices(scene, clip, times[:8])
    t_skin1 = best_time(lambda: anim.skin_positions(scene, world[0]))
    print(f"  skinning one pose: {t_skin1 * 1e3:.0f} ms = {VERTICES / t_skin1:,.0f} vertices/s")
    t_skin8 = best_time(lambda: anim.skin_positions(scene, world))
    print(f"  skinning 8 poses per call: {t_skin8 * 1e3:.0f} ms = "
          f"{8 * VERTICES / t_skin8:,.0f} vertices/s")


if __name__ == "__main__":
    main()
