"""The animation evaluator on synthetic scenes, checked against the spec's formulas.

``reference_track`` and ``reference_pose`` below restate spec 5.3/5.4 literally (one
time, one joint at a time, plain Python) so the vectorised evaluator can be compared
with them; other checks use closed-form values.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from mm3d2x import anim
from mm3d2x.report import Report, UsageError
from mm3d2x.scene import (
    FrameClip,
    InfluenceKind,
    Influences,
    Joint,
    JointKeys,
    KeyTrack,
    Point,
    Scene,
    SkeletalClip,
    SourceInfo,
)

# -- independent reference (spec 3, 5.3, 5.4, 6.2) ------------------------------------------


def axis_quat(axis: int, angle: float) -> np.ndarray:
    q = np.zeros(4)
    q[axis] = math.sin(angle / 2)
    q[3] = math.cos(angle / 2)
    return q


def hamilton(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    av, aw, bv, bw = a[:3], a[3], b[:3], b[3]
    return np.append(aw * bv + bw * av + np.cross(av, bv), aw * bw - av @ bv)


def ref_quat(euler: np.ndarray) -> np.ndarray:
    """q = qz ⊗ qy ⊗ qx."""
    return hamilton(hamilton(axis_quat(2, euler[2]), axis_quat(1, euler[1])), axis_quat(0, euler[0]))


def ref_matrix(euler: np.ndarray) -> np.ndarray:
    cx, sx = math.cos(euler[0]), math.sin(euler[0])
    cy, sy = math.cos(euler[1]), math.sin(euler[1])
    cz, sz = math.cos(euler[2]), math.sin(euler[2])
    rx = np.array([[1, 0, 0], [0, cx, -sx], [0, sx, cx]])
    ry = np.array([[cy, 0, sy], [0, 1, 0], [-sy, 0, cy]])
    rz = np.array([[cz, -sz, 0], [sz, cz, 0], [0, 0, 1]])
    return rz @ ry @ rx


def quat_rot(q: np.ndarray) -> np.ndarray:
    """Rotation matrix of a unit quaternion, by rotating the basis vectors."""
    q = q / np.linalg.norm(q)
    conj = q * np.array([-1, -1, -1, 1])
    cols = [hamilton(hamilton(q, np.append(e, 0.0)), conj)[:3] for e in np.eye(3)]
    return np.array(cols).T


def reference_track(frames, values, tf, loop, n, rotation):
    """Spec 5.3 ``track_value`` at time tf (in frames). None = NO_DELTA."""
    keys = sorted(zip(frames, values, strict=True), key=lambda k: k[0])
    cur = [k for k in keys if k[0] <= tf]
    nxt = [k for k in keys if k[0] > tf]
    cur = cur[-1] if cur else None
    nxt = nxt[0] if nxt else None
    if loop:
        cur = cur if cur is not None else keys[-1]
        nxt = nxt if nxt is not None else keys[0]
    if nxt is None:
        nxt = cur
    if cur is None:
        return None
    span = nxt[0] - cur[0]
    if span < 0:
        span += n
    tt = tf + n if tf < cur[0] else tf
    if not span > 0:
        return ref_quat(np.asarray(cur[1])) if rotation else np.asarray(cur[1], float)
    s = (tt - cur[0]) / span
    if rotation:
        qa, qb = ref_quat(np.asarray(cur[1])), ref_quat(np.asarray(nxt[1]))
        if qa @ qb < -1e-5:
            qb = -qb
        q = (1 - s) * qa + s * qb
        return q / np.linalg.norm(q)
    a, b = np.asarray(cur[1], float), np.asarray(nxt[1], float)
    return a + s * (b - a)


def reference_world(scene: Scene, clip: SkeletalClip, t: float, loop: bool) -> np.ndarray:
    """Spec 5.6 evaluator (playback wrap, delta composition), parents composed by
    recursion so any parent order works."""
    n = clip.frame_count
    tf = t * clip.fps
    if loop:
        while tf > n:
            tf -= n
    else:
        tf = min(tf, n)
    local = []
    for j, joint in enumerate(scene.joints):
        key = np.eye(4)
        keys = clip.keys.get(j)
        if keys is not None:
            if len(keys.rotation):
                q = reference_track(keys.rotation.frames, keys.rotation.values, tf, loop, n, True)
                if q is not None:
                    key[:3, :3] = quat_rot(q)
            if len(keys.translation):
                v = reference_track(keys.translation.frames, keys.translation.values, tf, loop,
                                    n, False)
                if v is not None:
                    key[:3, 3] = v
        rest = np.eye(4)
        rest[:3, :3] = ref_matrix(joint.rotation)
        rest[:3, 3] = joint.translation
        local.append(rest @ key)

    def world(j: int) -> np.ndarray:
        p = scene.joints[j].parent
        return local[j] if p < 0 else world(p) @ local[j]

    return np.array([world(j) for j in range(len(scene.joints))])


def reference_rest(scene: Scene) -> np.ndarray:
    def world(j: int) -> np.ndarray:
        m = np.eye(4)
        m[:3, :3] = ref_matrix(scene.joints[j].rotation)
        m[:3, 3] = scene.joints[j].translation
        p = scene.joints[j].parent
        return m if p < 0 else world(p) @ m

    return np.array([world(j) for j in range(len(scene.joints))])


def reference_skin(scene: Scene, world: np.ndarray) -> np.ndarray:
    """Spec 6.2 per vertex: weights > 1e-5, A⁻¹ as subtract-then-transpose."""
    rest = reference_rest(scene)
    out = []
    for v, p in enumerate(scene.positions):
        acc, total = np.zeros(3), 0.0
        for j, w in zip(scene.vertex_influences.joints[v], scene.vertex_influences.weights[v],
                        strict=True):
            if j >= 0 and w > 1e-5:
                local = rest[j][:3, :3].T @ (p - rest[j][:3, 3])
                acc += w * (world[j][:3, :3] @ local + world[j][:3, 3])
                total += w
        out.append(acc / total if total > 1e-5 else p)
    return np.array(out)


# -- synthetic scenes -----------------------------------------------------------------------


def track(frames, values) -> KeyTrack:
    return KeyTrack(np.array(frames, dtype=np.int64), np.array(values, dtype=np.float64))


def chain_scene(parents=(-1, 0, 1), version: str = "1.7") -> Scene:
    """Joints along +X, a vertex near each, skinned with mixed weights."""
    scene = Scene(name="synthetic", source=SourceInfo(format="mm3d", version=version))
    rng = np.random.default_rng(3)
    for j, p in enumerate(parents):
        scene.joints.append(Joint(f"j{j}", p, rotation=rng.uniform(-0.4, 0.4, 3),
                                  translation=np.array([1.0 + 0.1 * j, 0.2 * j, 0.0])))
    count = len(parents)
    scene.positions = rng.uniform(-1.0, 3.0, (4 * count, 3))
    inf = Influences.empty(scene.vertex_count)
    for v in range(scene.vertex_count):
        inf.joints[v, 0] = v % count
        inf.weights[v, 0] = 0.6
        if v % 2:
            inf.joints[v, 1] = (v + 1) % count
            inf.weights[v, 1] = 0.3
    scene.vertex_influences = inf
    scene.triangles = np.array([[i, i + 1, i + 2] for i in range(0, scene.vertex_count - 2, 3)])
    return scene


def wave_clip(count: int, *, frames: int = 12, fps: float = 10.0, loop: bool = False,
              first: int = 0) -> SkeletalClip:
    rng = np.random.default_rng(11)
    keys = {}
    for j in range(count):
        kf = [first, first + 4, frames - 2]
        keys[j] = JointKeys(rotation=track(kf, rng.uniform(-1.2, 1.2, (3, 3))),
                            translation=track([first + 2, frames - 1], rng.uniform(-0.5, 0.5, (2, 3))))
    return SkeletalClip("wave", fps=fps, frame_count=frames, loop=loop, keys=keys)


def single_rotation_clip(frames, angles_z, *, frame_count=10, fps=10.0, loop=False):
    values = [[0.0, 0.0, z] for z in angles_z]
    return SkeletalClip("z", fps=fps, frame_count=frame_count, loop=loop,
                        keys={0: JointKeys(rotation=track(frames, values))})


def one_joint_scene() -> Scene:
    scene = Scene(source=SourceInfo(format="mm3d", version="1.7"))
    scene.joints = [Joint("root")]
    scene.positions = np.array([[1.0, 0.0, 0.0]])
    inf = Influences.empty(1)
    inf.joints[0, 0] = 0
    inf.weights[0, 0] = 1.0
    scene.vertex_influences = inf
    return scene


def z_angle(scene: Scene, clip: SkeletalClip, t: float, **kw) -> float:
    q = anim.skeletal_local_pose(scene, clip, np.array([t]), **kw).rotations[0, 0]
    return 2.0 * math.atan2(q[2], q[3])


# -- rotations ------------------------------------------------------------------------------


def test_euler_matrix_and_quaternion_conventions() -> None:
    rng = np.random.default_rng(0)
    angles = rng.uniform(-3.0, 3.0, (50, 3))
    mats = anim.euler_to_matrix(angles)
    quats = anim.euler_to_quat(angles)
    for a, m, q in zip(angles, mats, quats, strict=True):
        np.testing.assert_allclose(m, ref_matrix(a), atol=1e-14)
        np.testing.assert_allclose(q, ref_quat(a), atol=1e-14)
        np.testing.assert_allclose(quat_rot(q), m, atol=1e-13)
    np.testing.assert_allclose(anim.quat_to_matrix(quats * 3.0), mats, atol=1e-13)  # normalises
    back = anim.matrix_to_quat(mats)
    assert (back[:, 3] >= 0).all()
    np.testing.assert_allclose(np.abs(np.sum(back * quats, axis=1)), 1.0, atol=1e-13)


def test_matrix_to_euler_formula_and_gimbal_lock() -> None:
    rng = np.random.default_rng(1)
    angles = rng.uniform(-1.5, 1.5, (40, 3))
    np.testing.assert_allclose(anim.matrix_to_euler(anim.euler_to_matrix(angles)), angles,
                               atol=1e-12)
    locked = anim.euler_to_matrix(np.array([0.3, math.pi / 2, 0.2]))
    e = anim.matrix_to_euler(locked)
    assert e[2] == 0.0 and e[1] == pytest.approx(math.pi / 2)
    np.testing.assert_allclose(anim.euler_to_matrix(e), locked, atol=1e-7)
    # The program's threshold snaps a pitch 1e-3 rad off 90°; the exact variant does not.
    near = anim.euler_to_matrix(np.array([0.3, math.pi / 2 - 1e-3, 0.2]))
    snapped = anim.matrix_to_euler(near)
    assert snapped[1] == pytest.approx(math.pi / 2) and snapped[2] == 0.0
    assert np.abs(anim.euler_to_matrix(snapped) - near).max() > 5e-4
    np.testing.assert_allclose(anim.euler_to_matrix(anim.matrix_to_euler_exact(near)), near,
                               atol=1e-12)
    mats = anim.euler_to_matrix(rng.uniform(-3, 3, (200, 3)))
    np.testing.assert_allclose(anim.euler_to_matrix(anim.matrix_to_euler_exact(mats)), mats,
                               atol=1e-12)
    np.testing.assert_allclose(anim.euler_to_matrix(anim.matrix_to_euler_exact(locked)), locked,
                               atol=1e-12)


def test_quat_multiply_and_compose_decompose() -> None:
    rng = np.random.default_rng(2)
    a, b = anim.euler_to_quat(rng.uniform(-2, 2, (2, 20, 3)))
    ab = anim.quat_multiply(a, b)
    for x, y, z in zip(a, b, ab, strict=True):
        np.testing.assert_allclose(z, hamilton(x, y), atol=1e-14)
    t = rng.uniform(-5, 5, (20, 3))
    m = anim.compose_matrix(t, ab)
    np.testing.assert_allclose(m[:, :3, :3], anim.quat_to_matrix(a) @ anim.quat_to_matrix(b),
                               atol=1e-13)
    t2, q2, s2 = anim.decompose_matrix(m)
    np.testing.assert_allclose(t2, t, atol=1e-14)
    np.testing.assert_allclose(np.abs(np.sum(q2 * ab, axis=1)), 1.0, atol=1e-12)
    np.testing.assert_allclose(s2, 1.0, atol=1e-12)


# -- skeleton -------------------------------------------------------------------------------


def test_rest_world_matches_recursive_reference() -> None:
    scene = chain_scene((-1, 0, 1, 1, 0))
    np.testing.assert_allclose(anim.rest_world_matrices(scene), reference_rest(scene), atol=1e-13)
    order = anim.joint_order(scene)
    position = {int(j): i for i, j in enumerate(order)}
    assert all(position[p.parent] < position[j] for j, p in enumerate(scene.joints) if p.parent >= 0)


def test_forward_parent_reference_is_evaluated_topologically() -> None:
    # Joint 0's parent (2) comes later: the program would place it as a root.
    scene = chain_scene((2, -1, 1))
    report = Report()
    parents = anim.joint_parents(scene, report)
    assert list(parents) == [2, -1, 1]
    assert report.has("joint-parent-forward") and not report.errors
    world = anim.rest_world_matrices(scene)
    np.testing.assert_allclose(world, reference_rest(scene), atol=1e-13)
    assert list(anim.joint_order(scene)) == [1, 2, 0]


@pytest.mark.parametrize(
    ("parents", "code", "expected"),
    [
        ((-1, 1, 1), "joint-parent-self-rooted", [-1, -1, 1]),
        ((-1, 2, 1), "joint-parent-cycle", [-1, -1, 1]),
        ((2, 0, 1), "joint-parent-cycle", [-1, 0, 1]),
        ((-1, -5, 0), "joint-parent-invalid-rooted", [-1, -1, 0]),
        ((-1, 7, 0), "joint-parent-invalid-rooted", [-1, -1, 0]),
    ],
)
def test_bad_parents_become_roots_with_errors(parents, code, expected) -> None:
    scene = chain_scene(parents)
    report = Report()
    assert list(anim.joint_parents(scene, report)) == expected
    assert code in [e.code for e in report.errors]
    # The fixed hierarchy evaluates: roots at their own local transform.
    world = anim.rest_world_matrices(scene)
    for j, p in enumerate(expected):
        local = np.eye(4)
        local[:3, :3] = ref_matrix(scene.joints[j].rotation)
        local[:3, 3] = scene.joints[j].translation
        want = local if p < 0 else world[p] @ local
        np.testing.assert_allclose(world[j], want, atol=1e-13)


# -- clip timing ----------------------------------------------------------------------------


@pytest.mark.parametrize("bad", [0.0, -5.0, float("nan"), float("inf"), float("-inf")])
def test_unusable_fps_falls_back_with_warning(bad: float) -> None:
    report = Report()
    skel = SkeletalClip("s", fps=bad, frame_count=6)
    frame = FrameClip("f", fps=bad, frame_count=5)
    assert anim.clip_fps(skel, report) == 30.0
    assert anim.clip_fps(frame, report) == 10.0
    assert [e.code for e in report.warnings] == ["clip-fps-invalid"] * 2
    assert anim.clip_duration(skel) == pytest.approx(6 / 30)
    scene = one_joint_scene()
    scene.skeletal_clips = [skel]
    report = Report()
    bake = anim.bake_skeletal(scene, skel, report=report)
    assert report.has("clip-fps-invalid")
    assert bake.fps == 30.0 and bake.times[-1] == pytest.approx(0.2)
    assert np.isfinite(bake.translations).all()


def test_effective_loop_rules() -> None:
    clip = SkeletalClip("c", frame_count=4)
    looped = SkeletalClip("c", frame_count=4, loop=True)
    old = Scene(source=SourceInfo(format="mm3d", version="1.5"))
    new = Scene(source=SourceInfo(format="mm3d", version="1.7"))
    foreign = Scene(source=SourceInfo(format="gltf", version="2.0"))
    assert anim.effective_loop(old, clip) is True
    assert anim.effective_loop(old, clip, legacy_loop=False) is False
    assert anim.effective_loop(new, clip) is False
    assert anim.effective_loop(new, looped, legacy_loop=False) is True
    assert anim.effective_loop(foreign, clip) is False
    assert anim.effective_loop(foreign, looped) is True


def test_loop_bit_of_17_clip_wraps_even_without_legacy_loop() -> None:
    scene = one_joint_scene()  # version 1.7
    clip = single_rotation_clip([3, 6], [0.5, 1.0], loop=True)
    scene.skeletal_clips = [clip]
    assert z_angle(scene, clip, 0.0, legacy_loop=False) == pytest.approx(0.714102, abs=1e-6)
    clip.loop = False
    assert z_angle(scene, clip, 0.0, legacy_loop=False) == pytest.approx(0.0, abs=1e-15)


def test_animated_joints_is_the_union_over_clips() -> None:
    scene = chain_scene((-1, 0, 1, 2))
    scene.skeletal_clips = [
        SkeletalClip("a", frame_count=3, keys={2: JointKeys(rotation=track([0], [[0, 0, 1]]))}),
        SkeletalClip("b", frame_count=3, keys={0: JointKeys(translation=track([1], [[1, 0, 0]])),
                                               3: JointKeys()}),
    ]
    assert list(anim.animated_joints(scene)) == [0, 2]
    assert list(anim.bake_skeletal(scene, scene.skeletal_clips[0]).joints) == [0, 2]


# -- track evaluation -----------------------------------------------------------------------


def test_nlerp_value_matches_program() -> None:
    scene = one_joint_scene()
    clip = single_rotation_clip([0, 7], [1.0, 0.5])
    scene.skeletal_clips = [clip]
    assert z_angle(scene, clip, 0.4) == pytest.approx(0.714102, abs=5e-7)
    assert abs(z_angle(scene, clip, 0.4) - 0.714286) > 1e-4  # not slerp / Euler lerp


def test_loop_wrap_values_match_program() -> None:
    scene = one_joint_scene()
    clip = single_rotation_clip([3, 6], [0.5, 1.0], loop=True)
    scene.skeletal_clips = [clip]
    assert z_angle(scene, clip, 0.0) == pytest.approx(0.714102, abs=5e-7)
    assert z_angle(scene, clip, 0.9) == pytest.approx(0.785898, abs=5e-7)
    # t and t + T, and t == T (kept, not wrapped): the wrapped segment reaches 0.5 at T+0.3.
    assert z_angle(scene, clip, 0.9 + 1.0) == pytest.approx(0.785898, abs=5e-7)
    assert z_angle(scene, clip, 1.0) == pytest.approx(z_angle(scene, clip, 0.0), abs=1e-12)


def test_non_loop_rest_before_first_key_jump_and_hold() -> None:
    scene = one_joint_scene()
    clip = single_rotation_clip([3, 6], [0.5, 1.0])
    scene.skeletal_clips = [clip]
    assert z_angle(scene, clip, 0.0) == 0.0
    assert z_angle(scene, clip, 0.2999) == 0.0  # rest right up to the key
    assert z_angle(scene, clip, 0.3) == pytest.approx(0.5, abs=1e-12)  # 3/10, exact jump
    assert z_angle(scene, clip, 0.8) == pytest.approx(1.0, abs=1e-12)
    assert z_angle(scene, clip, 5.0) == pytest.approx(1.0, abs=1e-12)  # after the end: hold


def test_shortest_path_flip() -> None:
    scene = one_joint_scene()
    # 170° → −170°: the short way passes through 180°, not through 0°.
    clip = single_rotation_clip([0, 4], [math.radians(170), math.radians(-170)])
    scene.skeletal_clips = [clip]
    assert abs(z_angle(scene, clip, 0.2)) == pytest.approx(math.pi, abs=1e-9)


def test_key_translation_is_rotated_by_rest_rotation() -> None:
    scene = one_joint_scene()
    scene.joints[0].rotation = np.array([0.0, 0.0, math.pi / 2])
    scene.joints[0].translation = np.array([5.0, 0.0, 0.0])
    clip = SkeletalClip("t", fps=10, frame_count=2, keys={
        0: JointKeys(translation=track([0], [[1.0, 0.0, 0.0]]),
                     rotation=track([0], [[0.0, 0.0, math.pi / 2]]))})
    pose = anim.skeletal_local_pose(scene, clip, np.array([0.0]))
    np.testing.assert_allclose(pose.translations[0, 0], [5.0, 1.0, 0.0], atol=1e-15)
    np.testing.assert_allclose(anim.quat_to_matrix(pose.rotations[0, 0]),
                               ref_matrix(np.array([0, 0, math.pi])), atol=1e-15)


@pytest.mark.parametrize("loop", [False, True])
def test_vectorised_pose_matches_reference_evaluator(loop: bool) -> None:
    scene = chain_scene((-1, 0, 1, 0))
    clip = wave_clip(4, frames=12, loop=loop, first=2)
    scene.skeletal_clips = [clip]
    times = np.concatenate([np.linspace(0.0, 2.5, 61), np.arange(13) / 10.0])
    world = anim.skeletal_world_matrices(scene, clip, times)
    skinned = anim.skin_positions(scene, world)
    for i, t in enumerate(times):
        ref = reference_world(scene, clip, float(t), loop)
        np.testing.assert_allclose(world[i], ref, atol=1e-12)
        np.testing.assert_allclose(skinned[i], reference_skin(scene, ref), atol=1e-12)


def test_empty_clip_stays_at_rest() -> None:
    scene = chain_scene()
    clip = wave_clip(3)
    clip.frame_count = 0
    np.testing.assert_allclose(anim.skeletal_world_matrices(scene, clip, np.array([0.0, 1.0])),
                               np.broadcast_to(anim.rest_world_matrices(scene), (2, 3, 4, 4)),
                               atol=1e-14)


# -- skinning -------------------------------------------------------------------------------


def test_weights_normalised_thresholded_and_remainders() -> None:
    scene = chain_scene((-1, 0))
    scene.positions = np.array([[0.5, 0.2, 0.1]] * 5)
    inf = Influences.empty(5)
    # v0: 60 % alone = 100 %; v1: remainder entry resolved by the reader to 0.4;
    # v2: weights at/below 1e-5 and negative ignored; v3: nothing usable → rest.
    inf.joints[0, 0], inf.weights[0, 0] = 1, 0.6
    inf.joints[1, :2] = [0, 1]
    inf.weights[1, :2] = [0.6, 0.4]
    inf.kinds[1, 1] = InfluenceKind.REMAINDER
    inf.joints[2, :3] = [0, 1, 1]
    inf.weights[2, :3] = [0.5, 1e-5, -0.3]
    inf.joints[3, :2] = [0, 1]
    inf.weights[3, :2] = [1e-5, -1.0]
    scene.vertex_influences = inf
    joints, weights = anim.effective_weights(inf)
    np.testing.assert_allclose(weights[:, :3], [[1, 0, 0], [0.6, 0.4, 0], [1, 0, 0], [0, 0, 0],
                                                [0, 0, 0]], atol=1e-15)
    assert (joints == inf.joints).all()
    clip = wave_clip(2)
    world = anim.skeletal_world_matrices(scene, clip, np.array([0.35]))[0]
    skinned = anim.skin_positions(scene, world)
    np.testing.assert_allclose(skinned, reference_skin(scene, world), atol=1e-13)
    np.testing.assert_allclose(skinned[3], scene.positions[3], atol=0)
    np.testing.assert_allclose(skinned[4], scene.positions[4], atol=0)  # no influences


def test_corner_normals_rotate_with_blended_joints() -> None:
    scene = one_joint_scene()
    scene.joints.append(Joint("b", 0, translation=np.array([1.0, 0, 0])))
    scene.positions = np.array([[0.0, 0, 0], [1, 0, 0], [0, 1, 0], [2, 0, 0]])
    scene.triangles = np.array([[0, 1, 2], [1, 3, 2]])
    inf = Influences.empty(4)
    inf.joints[0, 0], inf.weights[0, 0] = 0, 1.0
    inf.joints[1, :2], inf.weights[1, :2] = [0, 1], [0.5, 0.5]
    inf.joints[2, 0], inf.weights[2, 0] = 1, 0.7
    scene.vertex_influences = inf  # vertex 3: none
    rest = anim.rest_world_matrices(scene)
    world = rest.copy()
    world[1] = rest[1] @ anim.compose_matrix(np.zeros(3), anim.euler_to_quat(np.array([0, 0, math.pi / 2])))
    normals = np.tile(np.array([1.0, 0.0, 0.0]), (2, 3, 1))
    out = anim.skin_corner_normals(scene, world, normals)
    np.testing.assert_allclose(out[0, 0], [1, 0, 0], atol=1e-15)  # joint 0 did not move
    np.testing.assert_allclose(out[0, 1], np.array([1, 1, 0]) / math.sqrt(2), atol=1e-15)
    np.testing.assert_allclose(out[0, 2], [0, 1, 0], atol=1e-15)
    np.testing.assert_allclose(out[1, 0], out[0, 1], atol=0)  # same vertex, same result
    np.testing.assert_array_equal(out[1, 1], [1.0, 0.0, 0.0])  # vertex 3: no influence
    np.testing.assert_allclose(out[1, 2], [0, 1, 0], atol=1e-15)
    many = anim.skin_corner_normals(scene, np.stack([rest, world]), normals)
    np.testing.assert_allclose(many[0], normals, atol=1e-15)
    np.testing.assert_allclose(many[1], out, atol=0)


def test_points_rigid_blended_and_nonpositive() -> None:
    scene = chain_scene((-1, 0))
    scene.points = [Point("rigid", np.array([0.1, 0.2, 0.3]), np.array([1.0, 2.0, 3.0])),
                    Point("blend", np.array([0.0, 0.5, 0.0]), np.array([-1.0, 0.5, 2.0])),
                    Point("zero", np.array([0.3, 0.0, 0.0]), np.array([4.0, 0.0, 1.0])),
                    Point("free", np.array([0.0, 0.0, 0.2]), np.array([0.0, 1.0, 0.0]))]
    inf = Influences.empty(4)
    inf.joints[0, 0], inf.weights[0, 0] = 1, 0.3
    inf.joints[1, :2], inf.weights[1, :2] = [0, 1], [0.25, 0.75]
    inf.joints[2, :2], inf.weights[2, :2] = [0, 1], [0.5, -0.5]
    scene.point_influences = inf
    clip = wave_clip(2)
    world = anim.skeletal_world_matrices(scene, clip, np.array([0.55]))[0]
    report = Report()
    posed = anim.pose_points(scene, world, report)
    rest_world = reference_rest(scene)
    pmats = []
    for p in scene.points:
        m = np.eye(4)
        m[:3, :3] = ref_matrix(p.rotation)
        m[:3, 3] = p.position
        pmats.append(m)
    skin = [world[j] @ np.linalg.inv(rest_world[j]) for j in range(2)]
    np.testing.assert_allclose(posed[0], skin[1] @ pmats[0], atol=1e-12)  # rigid
    m0, m1 = skin[0] @ pmats[1], skin[1] @ pmats[1]
    np.testing.assert_allclose(posed[1, :3, 3], 0.25 * m0[:3, 3] + 0.75 * m1[:3, 3], atol=1e-12)
    axes = 0.25 * m0[:3, :3] + 0.75 * m1[:3, :3]
    axes /= np.linalg.norm(axes, axis=0)
    sp = -axes[2, 0]
    cp = math.sqrt(1 - sp * sp)
    euler = np.array([math.atan2(axes[2, 1] / cp, axes[2, 2] / cp), math.atan2(sp, cp),
                      math.atan2(axes[1, 0] / cp, axes[0, 0] / cp)])
    np.testing.assert_allclose(posed[1, :3, :3], ref_matrix(euler), atol=1e-12)
    np.testing.assert_allclose(posed[2], pmats[2], atol=1e-14)  # Σw ≤ 0: rest, not origin
    np.testing.assert_allclose(posed[3], pmats[3], atol=1e-14)  # no influence
    codes = report.codes()
    assert codes.count("point-multi-influence") == 2
    assert codes.count("point-weights-nonpositive") == 1
    # Many times at once give, time by time, the single-time results (the number of
    # times differs from the number of blended points on purpose).
    times = np.array([0.0, 0.2, 0.55])
    worlds = anim.skeletal_world_matrices(scene, clip, times)
    many = anim.pose_points(scene, worlds)
    for i in range(len(times)):
        np.testing.assert_allclose(many[i], anim.pose_points(scene, worlds[i]), atol=1e-14)


# -- frame clips ----------------------------------------------------------------------------


def frame_scene(frames: int = 5, loop: bool = False, fps: float = 10.0) -> tuple[Scene, FrameClip]:
    scene = Scene(source=SourceInfo(format="mm3d", version="1.7"))
    scene.positions = np.array([[0.0, 0, 0], [1, 0, 0], [0, 1, 0]])
    scene.triangles = np.array([[0, 1, 2]])
    scene.points = [Point("tag", np.zeros(3), np.zeros(3))]
    pos = np.array([scene.positions + [0, 0, f] for f in range(frames)], dtype=np.float32)
    clip = FrameClip("walk", fps=fps, frame_count=frames, loop=loop, positions=pos,
                     point_rotations=np.array([[[0, 0, 0.1 * f]] for f in range(frames)]),
                     point_positions=np.array([[[f, 0, 0]] for f in range(frames)], float))
    scene.frame_clips = [clip]
    return scene, clip


@pytest.mark.parametrize("dtype", [np.float32, np.float64])
def test_frame_index_lands_on_frame_at_f_over_fps(dtype) -> None:
    # 1,000 frames = 100 s: float32 times stay within the 1e-4-frame bias that far.
    scene, clip = frame_scene(frames=1000)
    fps = dtype(10.0)
    for f in range(1000):
        t = dtype(f) / fps  # computed in that precision
        assert anim.frame_index(scene, clip, float(t)) == f
        if f:
            assert anim.frame_index(scene, clip, float(t) - 2e-5) == f - 1  # just before
    got = anim.frame_indices(scene, clip, np.arange(1000, dtype=dtype) / fps)
    assert list(got) == list(range(1000))


def test_frame_wrap_and_hold() -> None:
    scene, clip = frame_scene(frames=5)
    assert anim.frame_index(scene, clip, 0.0999) == 0
    assert anim.frame_index(scene, clip, 0.45) == 4
    assert anim.frame_index(scene, clip, 0.5) == 4  # t ≥ F·spf, non-loop: last frame holds
    assert anim.frame_index(scene, clip, 99.0) == 4
    clip.loop = True
    assert anim.frame_index(scene, clip, 0.5) == 0  # t ≥ F·spf wraps (≥, unlike skeletal)
    assert anim.frame_index(scene, clip, 0.73) == 2
    empty = FrameClip("e", frame_count=0)
    assert anim.frame_index(scene, empty, 0.0) is None


def test_frame_positions_normals_points() -> None:
    scene, clip = frame_scene(frames=3)
    scene.skeletal_clips = [SkeletalClip("walk", frame_count=2)]
    got = anim.vertex_positions(scene, "frame:walk", 0.2)
    assert got.dtype == np.float64
    np.testing.assert_array_equal(got, clip.positions[2])
    np.testing.assert_array_equal(anim.vertex_positions(scene, "frame_0", 0.1), clip.positions[1])
    # A shared name means the skeletal clip (no joints: rest positions).
    np.testing.assert_array_equal(anim.vertex_positions(scene, "walk", 0.2), scene.positions)
    np.testing.assert_array_equal(anim.vertex_positions(scene, clip, 0.1), clip.positions[1])
    with pytest.raises(UsageError, match="nope"):
        anim.vertex_positions(scene, "frame:nope", 0.0)
    with pytest.raises(UsageError, match="frame 3"):
        anim.frame_vertex_normals(scene, clip, 3)
    normals = anim.frame_vertex_normals(scene, clip, 1)
    np.testing.assert_allclose(normals, [[0, 0, 1]] * 3, atol=1e-7)
    pts = anim.frame_point_matrices(scene, clip, 2)
    np.testing.assert_allclose(pts[0, :3, 3], [2, 0, 0])
    np.testing.assert_allclose(pts[0, :3, :3], ref_matrix(np.array([0, 0, 0.2])), atol=1e-15)
    np.testing.assert_allclose(anim.point_transforms(scene, "frame:walk", 0.2), pts)


def test_frame_bake_times_frames_points() -> None:
    scene, clip = frame_scene(frames=4, fps=8.0)
    bake = anim.bake_frame_clip(scene, clip)
    np.testing.assert_allclose(bake.times, [0, 0.125, 0.25, 0.375, 0.5])
    assert list(bake.frames) == [0, 1, 2, 3, 3] and bake.duration == 0.5 and not bake.loop
    assert bake.point_matrices.shape == (5, 1, 4, 4)
    np.testing.assert_allclose(bake.point_matrices[:, 0, 0, 3], [0, 1, 2, 3, 3])
    clip.loop = True
    bake = anim.bake_frame_clip(scene, clip)
    assert list(bake.frames) == [0, 1, 2, 3, 0] and bake.loop and bake.stored_loop
    assert bake.clip_id == "frame_0"


# -- skeletal baking ------------------------------------------------------------------------


def test_dense_bake_samples_jumps_and_end() -> None:
    scene = one_joint_scene()
    clip = single_rotation_clip([3, 6], [0.5, 1.0], frame_count=10, fps=10.0)
    scene.skeletal_clips = [clip]
    bake = anim.bake_skeletal(scene, clip)
    delta = 1.0 / (1000 * 10.0)
    expected = np.sort(np.append(np.arange(11) / 10.0, 0.3 - delta))
    np.testing.assert_allclose(bake.times, expected, atol=1e-15)
    assert np.float32(bake.times[3]) != np.float32(bake.times[4])  # distinct in float32
    angles = 2 * np.arctan2(bake.rotations[:, 0, 2], bake.rotations[:, 0, 3])
    assert angles[3] == 0.0 and angles[4] == pytest.approx(0.5)  # rest, then the key
    assert angles[-1] == pytest.approx(1.0)  # held pose at T
    assert bake.duration == 1.0 and not bake.loop and bake.clip_id == "skeletal_0"


def test_loop_bake_end_equals_wrapped_value_no_jump_samples() -> None:
    scene = one_joint_scene()
    clip = single_rotation_clip([3, 6], [0.5, 1.0], loop=True)
    scene.skeletal_clips = [clip]
    bake = anim.bake_skeletal(scene, clip)
    np.testing.assert_allclose(bake.times, np.arange(11) / 10.0, atol=1e-15)
    np.testing.assert_allclose(abs(bake.rotations[-1, 0] @ bake.rotations[0, 0]), 1.0, atol=1e-12)
    angles = 2 * np.arctan2(bake.rotations[:, 0, 2], bake.rotations[:, 0, 3])
    assert angles[0] == pytest.approx(0.714102, abs=5e-7)


def test_bake_quaternions_are_sign_continuous() -> None:
    scene = one_joint_scene()
    clip = single_rotation_clip([0, 9], [0.0, 6.0], frame_count=10)
    scene.skeletal_clips = [clip]
    q = anim.bake_skeletal(scene, clip).rotations[:, 0]
    assert (np.sum(q[1:] * q[:-1], axis=1) >= 0).all()


def test_bake_point_matrices_follow_pose() -> None:
    scene = chain_scene((-1, 0))
    scene.points = [Point("p", np.zeros(3), np.array([1.0, 1.0, 0.0]))]
    inf = Influences.empty(1)
    inf.joints[0, 0], inf.weights[0, 0] = 1, 1.0
    scene.point_influences = inf
    clip = wave_clip(2)
    scene.skeletal_clips = [clip]
    bake = anim.bake_skeletal(scene, clip)
    world = anim.skeletal_world_matrices(scene, clip, bake.times)
    np.testing.assert_allclose(bake.point_matrices, anim.pose_points(scene, world), atol=1e-14)


@pytest.mark.parametrize("loop", [False, True])
def test_sparse_bake_stays_within_tolerance_at_every_frame(loop: bool) -> None:
    scene = chain_scene((-1, 0, 1, 0))
    clip = wave_clip(4, frames=40, fps=24.0, loop=loop, first=3)
    scene.skeletal_clips = [clip]
    tol = 1e-4
    sparse = anim.bake_skeletal(scene, clip, sparse=True, tolerance=tol)
    dense = anim.bake_skeletal(scene, clip)
    assert sparse.times[0] == 0.0 and sparse.times[-1] == pytest.approx(dense.duration)
    assert len(sparse.times) < len(dense.times)
    assert set(np.round(sparse.times, 9)) <= set(np.round(dense.times, 9))
    # Replay with lerp / slerp, skin, compare with the exact pose at every frame.
    frames = np.arange(clip.frame_count) / clip.fps
    played = anim.interpolate_samples(sparse.times, anim.LocalPose(sparse.translations,
                                                                   sparse.rotations), frames)
    rest_t = np.array([j.translation for j in scene.joints])
    rest_q = anim.euler_to_quat(np.array([j.rotation for j in scene.joints]))
    full = anim.LocalPose(np.broadcast_to(rest_t, (len(frames), 4, 3)).copy(),
                          np.broadcast_to(rest_q, (len(frames), 4, 4)).copy())
    full.translations[:, sparse.joints] = played.translations
    full.rotations[:, sparse.joints] = played.rotations
    approx = anim.skin_positions(scene, anim.local_to_world(scene, full))
    exact = anim.skin_positions(scene, anim.skeletal_world_matrices(scene, clip, frames))
    diag = anim.rest_bbox_diagonal(scene)
    assert np.abs(approx - exact).max() <= tol * diag
    # A coarser tolerance keeps fewer samples.
    coarse = anim.bake_skeletal(scene, clip, sparse=True, tolerance=1e-2)
    assert len(coarse.times) <= len(sparse.times)


def test_group_corner_normals_follow_a_rigid_pose() -> None:
    """A mesh bound to one joint and turned rigidly: the skinned corner normals equal
    the normals recomputed from the posed vertices (smoothing is rotation invariant)."""
    from mm3d2x.normals import corner_normals
    from mm3d2x.scene import Group

    rng = np.random.default_rng(5)
    scene = one_joint_scene()
    # A closed, bumpy octahedron: two groups with different smoothing angles.
    base = np.array([[1, 0, 0], [-1, 0, 0], [0, 1, 0], [0, -1, 0], [0, 0, 1], [0, 0, -1]], float)
    scene.positions = base * rng.uniform(0.8, 1.2, (6, 1))
    scene.triangles = np.array([[0, 2, 4], [2, 1, 4], [1, 3, 4], [3, 0, 4],
                                [2, 0, 5], [1, 2, 5], [3, 1, 5], [0, 3, 5]])
    scene.groups = [Group("top", np.arange(4), smoothness=255, smooth_angle=80),
                    Group("bottom", np.arange(4, 8), smoothness=128, smooth_angle=30)]
    inf = Influences.empty(6)
    inf.joints[:, 0] = 0
    inf.weights[:, 0] = 0.6
    scene.vertex_influences = inf
    clip = SkeletalClip("turn", fps=10, frame_count=4, keys={
        0: JointKeys(rotation=track([0, 3], [[0.3, -0.7, 1.1], [1.0, 0.2, -0.4]]),
                     translation=track([0], [[0.5, 2.0, -1.0]]))})
    world = anim.skeletal_world_matrices(scene, clip, np.array([0.17]))[0]
    rest_normals = corner_normals(scene).final
    turned = anim.skin_corner_normals(scene, world, rest_normals)
    posed = Scene(positions=anim.skin_positions(scene, world), triangles=scene.triangles,
                  groups=scene.groups)
    np.testing.assert_allclose(turned, corner_normals(posed).final, atol=2e-6)  # float32 flats
    rot = world[0, :3, :3]
    np.testing.assert_allclose(turned, rest_normals @ rot.T, atol=1e-12)


def test_dense_bake_adds_subframe_samples_only_where_players_would_stray() -> None:
    # A 170° turn between keys two frames apart: NLERP's uneven speed differs visibly
    # from slerp between the per-frame samples.
    scene = one_joint_scene()
    clip = single_rotation_clip([0, 2], [0.0, 2.97], frame_count=3, fps=10.0)
    scene.skeletal_clips = [clip]
    frames_only = anim.bake_skeletal(scene, clip, subframe_tolerance=None)
    np.testing.assert_allclose(frames_only.times, [0.0, 0.1, 0.2, 0.3])
    bake = anim.bake_skeletal(scene, clip)
    assert bake.times.size > frames_only.times.size
    assert set(np.round(frames_only.times, 12)) <= set(np.round(bake.times, 12))
    # Played back with slerp between samples, the vertex (1 unit from the joint) follows
    # the program's motion to the sub-frame tolerance × diagonal, and did not before.
    at = np.linspace(0.0, 0.3, 241)
    exact = anim.skeletal_local_pose(scene, clip, at).rotations[:, 0]

    def played_error(b: anim.SkeletalBake) -> float:
        pose = anim.LocalPose(b.translations, b.rotations)
        got = anim.interpolate_samples(b.times, pose, at).rotations[:, 0]
        v_exact = anim.quat_to_matrix(exact) @ np.array([1.0, 0, 0])
        v_got = anim.quat_to_matrix(got) @ np.array([1.0, 0, 0])
        return float(np.linalg.norm(v_exact - v_got, axis=-1).max())

    limit = anim.SUBFRAME_TOLERANCE * anim.rest_bbox_diagonal(scene)
    assert played_error(frames_only) > 10 * limit
    assert played_error(bake) <= limit
    # A gentle clip gets no extra samples.
    calm = single_rotation_clip([0, 2], [0.0, 0.01], frame_count=3, fps=10.0)
    scene.skeletal_clips.append(calm)
    np.testing.assert_allclose(anim.bake_skeletal(scene, calm).times, [0.0, 0.1, 0.2, 0.3])


def test_resampling_grid_samples_both_ends() -> None:
    from mm3d2x.anim import resample_grid

    count, times = resample_grid(1.0, 30.0)
    assert count == 31 and times[0] == 0 and times[-1] == 1.0
    count, times = resample_grid(1.02, 30.0)  # the end is off the grid: one more frame
    assert count == 32 and np.allclose(times[:-1], np.arange(31) / 30) and times[-1] == 1.02
    count, times = resample_grid(29.9999999 / 30, 30.0)  # within 1e-6 of a whole frame
    assert count == 31
    assert resample_grid(0.0, 24.0)[0] == 1


def test_keys_from_world_invert_the_evaluator() -> None:
    from mm3d2x.anim import keys_from_world, rest_local_matrices, skeletal_world_matrices
    from mm3d2x.scene import Joint, Scene, SkeletalClip

    scene = Scene(name="chain", positions=np.zeros((1, 3)), triangles=np.zeros((0, 3), np.int64))
    scene.joints = [Joint("a", -1, np.array([0.1, 0.2, 0.3]), np.array([1.0, 0, 0])),
                    Joint("b", 0, np.array([-0.4, 0.0, 0.5]), np.array([0, 2.0, 0]))]
    rng = np.random.default_rng(3)
    from mm3d2x.anim.rotations import rigid_matrix

    world = np.stack([np.stack([rigid_matrix(anim.euler_to_matrix(rng.normal(size=3)),
                                             rng.normal(size=3)) for _ in range(2)])
                      for _ in range(5)])
    keys = keys_from_world(world, np.array([-1, 0]), rest_local_matrices(scene))
    clip = SkeletalClip("c", fps=10, frame_count=5, keys=keys)
    posed = skeletal_world_matrices(scene, clip, np.arange(5) / 10)
    assert np.allclose(posed, world, atol=1e-9)
