"""MM3D2020 2.1 files the fork itself wrote (../shared/samples-mm3d2020) against
independent references: the 1.x originals they were converted from (read by the 1.x
reader), the fork's own OBJ and IQE exports of each file, and its re-saves."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import SAMPLE_FILES, SHARED, SHARED_SAMPLES, require, shared_sample
from test_mm3d_reader import _iqe_blends, _parse_obj

from mm3d2x import anim
from mm3d2x.mm3d.read.reader import read_mm3d
from mm3d2x.report import Report
from mm3d2x.scene import FrameClip, Playback, Scene, SkeletalClip

SAMPLES_2020 = SHARED / "samples-mm3d2020"
FOLDERS = sorted(SAMPLE_FILES)


def _stem(folder: str) -> str:
    return SAMPLE_FILES[folder].rsplit(".", 1)[0]


def _path_2020(folder: str, kind: str = "mm3d2020.mm3d") -> object:
    path = SAMPLES_2020 / folder / f"{_stem(folder)}.{kind}"
    require(path.is_file(), str(path))
    return path


def _read_2020(folder: str, kind: str = "mm3d2020.mm3d") -> tuple[Scene, Report]:
    report = Report()
    scene = read_mm3d(_path_2020(folder, kind), report=report,
                      texture_dirs=[SHARED_SAMPLES / folder])
    return scene, report


def _read_1x(folder: str) -> Scene:
    return read_mm3d(shared_sample(folder), report=Report())


def _size(scene: Scene) -> float:
    return float(np.linalg.norm(np.ptp(scene.positions, axis=0))) if scene.vertex_count else 1.0


def test_samples_folder_exists() -> None:
    # A missing reference folder is a failure, not a skip.
    assert SAMPLES_2020.is_dir(), SAMPLES_2020
    assert sorted(p.name for p in SAMPLES_2020.iterdir() if p.is_dir()) == FOLDERS


@pytest.mark.parametrize("folder", FOLDERS)
def test_magic_and_version(folder: str) -> None:
    scene, report = _read_2020(folder)
    assert (scene.source.magic, scene.source.version) == ("MM3D2020", "2.1")
    assert scene.editor.model_flags == 0x01  # layer bits, as the README says
    assert not [e for e in report if e.severity == "error"]


@pytest.mark.parametrize("folder", FOLDERS)
def test_scene_equals_1x_original(folder: str) -> None:
    new, _ = _read_2020(folder)
    old = _read_1x(folder)
    assert (new.vertex_count, new.triangle_count, len(new.groups), len(new.materials),
            len(new.textures), len(new.joints), len(new.points)) == (
        old.vertex_count, old.triangle_count, len(old.groups), len(old.materials),
        len(old.textures), len(old.joints), len(old.points))
    assert np.array_equal(new.positions, old.positions)
    assert np.array_equal(new.triangles, old.triangles)
    assert np.array_equal(new.uvs, old.uvs)
    for a, b in zip(new.groups, old.groups, strict=True):
        assert (a.name, a.material, a.smoothness, a.smooth_angle) == (
            b.name, b.material, b.smoothness, b.smooth_angle)
        assert np.array_equal(a.triangles, b.triangles)
    for a, b in zip(new.materials, old.materials, strict=True):
        assert (a.name, a.shading, a.texture, a.clamp_s, a.clamp_t, a.additive) == (
            b.name, b.shading, b.texture, b.clamp_s, b.clamp_t, False)
        for colour in ("ambient", "diffuse", "specular", "emissive"):
            assert np.array_equal(getattr(a, colour), getattr(b, colour))
        assert a.shininess == b.shininess
    assert [t.path for t in new.textures] == [t.path for t in old.textures]
    for a, b in zip(new.joints, old.joints, strict=True):
        assert (a.name, a.parent) == (b.name, b.parent)
        assert np.array_equal(a.rotation, b.rotation)
        assert np.array_equal(a.translation, b.translation)
        assert np.array_equal(a.scale, np.ones(3))
    for a, b in zip(new.points, old.points, strict=True):
        assert a.name == b.name
        assert np.array_equal(a.rotation, b.rotation)
        assert np.array_equal(a.position, b.position)
    for infl in ("vertex_influences", "point_influences"):
        x, y = getattr(new, infl), getattr(old, infl)
        assert np.array_equal(x.joints, y.joints)
        assert np.array_equal(x.kinds, y.kinds)
        assert np.array_equal(x.weights, y.weights)
    assert new.metadata == old.metadata
    assert [(c.kind, c.name) for _, c in new.clips()] == [(c.kind, c.name)
                                                          for _, c in old.clips()]
    for (_, a), (_, b) in zip(new.clips(), old.clips(), strict=True):
        assert a.fps == b.fps and a.loop == b.loop
        assert a.playback is Playback.PER_KEY
        # The fork keeps the 1.x timing: the length is the 1.x frame count.
        assert a.length == b.frame_count


def _fully_keyed_frames(clip: SkeletalClip) -> list[int]:
    """Frames (of a 1.x clip) at which every animated track has a key."""
    sets = [set(t.frames.tolist()) for k in clip.keys.values()
            for t in (k.rotation, k.translation) if len(t)]
    if not sets:
        return list(range(clip.frame_count))
    return sorted(set.intersection(*sets))


@pytest.mark.parametrize("folder", FOLDERS)
def test_poses_agree_with_1x_where_the_programs_agree(folder: str) -> None:
    """Spec §8: slerp vs NLERP and the new wrap rules differ between keys, not on them:
    skeletal clips agree at frames keyed on every animated track, frame clips at whole
    frames."""
    new, _ = _read_2020(folder)
    old = _read_1x(folder)
    size = _size(old)
    checked = 0
    for (cid, a), (_, b) in zip(new.clips(), old.clips(), strict=True):
        checked += 1
        if isinstance(b, SkeletalClip):
            frames = _fully_keyed_frames(b)
        else:
            frames = list(range(b.frame_count))
        assert frames, cid
        for f in frames:
            t = f / b.fps
            mine = anim.vertex_positions(new, a, t)
            ref = anim.vertex_positions(old, b, t)
            assert np.abs(mine - ref).max() <= 1e-6 * size, (cid, f)
            if new.points:
                pa = anim.point_transforms(new, a, t)
                pb = anim.point_transforms(old, b, t)
                assert np.abs(pa - pb).max() <= 1e-6 * max(size, 1.0), (cid, f)
    assert checked == len(old.skeletal_clips) + len(old.frame_clips)


@pytest.mark.parametrize("folder", FOLDERS)
def test_rest_geometry_and_uvs_match_fork_obj(folder: str) -> None:
    scene, _ = _read_2020(folder)
    path = _path_2020(folder, "mm3d2020.obj")
    v, vt, faces = _parse_obj(path.read_text(encoding="utf-8", errors="replace"))
    assert v.shape == scene.positions.shape
    assert np.allclose(v, scene.positions, rtol=2e-6, atol=2e-6)
    assert len(faces) == scene.triangle_count
    by_vertices: dict[tuple[int, ...], list[tuple[int, ...]]] = {}
    for fv, ft in faces:
        by_vertices.setdefault(fv, []).append(ft)
    obj_uv = np.empty_like(scene.uvs)
    for i, tri in enumerate(scene.triangles.tolist()):
        obj_uv[i] = vt[list(by_vertices[tuple(tri)].pop())]
    assert np.abs(obj_uv - scene.uvs).max() < 2e-6


def _iqe_joints(text: str) -> tuple[list[str], list[int], np.ndarray]:
    names, parents, pqs = [], [], []
    for line in text.splitlines():
        parts = line.split()
        if parts[:1] == ["joint"]:
            names.append(line.split('"')[1])
            parents.append(int(parts[-1]))
        elif parts[:1] == ["pq"] and len(names) > len(pqs):
            pqs.append([float(x) for x in parts[1:8]])
    return names, parents, np.array(pqs)


IQE_FOLDERS = [f for f in FOLDERS if f != "mm3d_model_hidden_test"]


@pytest.mark.parametrize("folder", IQE_FOLDERS)
def test_bind_pose_matches_fork_iqe(folder: str) -> None:
    """The fork's IQE export: joints with local pq (translation, unit quaternion
    x y z w), composed here into world transforms; IQE is Z-up, (x, y, z) → (z, x, y)."""
    scene, _ = _read_2020(folder)
    text = _path_2020(folder, "mm3d2020.iqe").read_text(encoding="utf-8", errors="replace")
    names, parents, pq = _iqe_joints(text)
    # The exporter lists the points after the joints, as joints of their own.
    count = len(scene.joints)
    assert names == [j.name for j in scene.joints] + [p.name for p in scene.points]
    if not count:
        return
    names, parents, pq = names[:count], parents[:count], pq[:count]
    local = anim.compose_matrix(pq[:, :3], pq[:, 3:7])
    world = local.copy()
    for j in anim.joint_order(scene):
        if parents[j] >= 0:
            world[j] = world[parents[j]] @ local[j]
    axes = np.zeros((4, 4))
    axes[0, 2] = axes[1, 0] = axes[2, 1] = axes[3, 3] = 1.0  # ours → IQE
    ours = axes @ anim.rest_world_matrices(scene)
    size = max(_size(scene), 1.0)
    assert np.abs(world[:, :3, 3] - ours[:, :3, 3]).max() < 2e-5 * size
    # Rotations up to the exporter's fixed change of basis on the right.
    basis = np.linalg.inv(ours[0, :3, :3]) @ world[0, :3, :3]
    assert np.abs(world[:, :3, :3] - ours[:, :3, :3] @ basis).max() < 2e-5


@pytest.mark.parametrize("folder", ["ms3d_bird", "cal3d_cally", "mm3d_model_equal_test"])
def test_influences_match_fork_iqe_blends(folder: str) -> None:
    scene, _ = _read_2020(folder)
    text = _path_2020(folder, "mm3d2020.iqe").read_text(encoding="utf-8", errors="replace")
    vp, vb = _iqe_blends(text)
    ours = scene.positions[:, [2, 0, 1]]
    vi = scene.vertex_influences
    total = np.where(vi.joints >= 0, vi.weights, 0).sum(axis=1)
    assert len(vp)
    for i in range(len(vp)):
        candidates = np.flatnonzero(np.abs(ours - vp[i]).max(axis=1) < 1e-4 * (
            1 + np.abs(vp[i]).max()))
        assert candidates.size, i
        ok = False
        for c in candidates:
            mine = {int(j): w / total[c] for j, w in zip(vi.joints[c], vi.weights[c],
                                                        strict=True) if j >= 0 and w > 1e-5}
            ok |= mine.keys() == vb[i].keys() and all(abs(mine[j] - vb[i][j]) < 2e-6
                                                      for j in mine)
        assert ok, (i, vb[i])


# -- re-saves --------------------------------------------------------------------------


def _clip_keys(clip: SkeletalClip | FrameClip) -> list:
    if isinstance(clip, SkeletalClip):
        return [(j, kind, getattr(k, kind)) for j, k in sorted(clip.keys.items())
                for kind in ("rotation", "translation", "scale")]
    return [(j, kind, getattr(k, kind)) for j, k in sorted((clip.point_keys or {}).items())
            for kind in ("rotation", "translation", "scale")]


@pytest.mark.parametrize("folder", FOLDERS)
def test_resave_gives_the_same_scene(folder: str) -> None:
    a, _ = _read_2020(folder)
    b, report = _read_2020(folder, "mm3d2020.resave.mm3d")
    assert np.array_equal(a.positions, b.positions)
    assert np.array_equal(a.triangles, b.triangles)
    assert np.array_equal(a.uvs, b.uvs)
    assert [g.name for g in a.groups] == [g.name for g in b.groups]
    assert [(j.name, j.parent) for j in a.joints] == [(j.name, j.parent) for j in b.joints]
    assert a.metadata == b.metadata
    assert [(c.kind, c.name, c.frame_count) for _, c in a.clips()] == [
        (c.kind, c.name, c.frame_count) for _, c in b.clips()]
    for (_, x), (_, y) in zip(a.clips(), b.clips(), strict=True):
        assert np.array_equal(x.frame_times, y.frame_times) and x.length == y.length
        for (ja, ka, ta), (jb, kb, tb) in zip(_clip_keys(x), _clip_keys(y), strict=True):
            assert (ja, ka) == (jb, kb)
            assert np.array_equal(ta.frames, tb.frames)
            assert np.array_equal(ta.modes(), tb.modes())
            assert np.allclose(ta.values, tb.values, rtol=0, atol=1e-12)
        if isinstance(x, FrameClip):
            assert np.array_equal(x.key_modes, y.key_modes)
            assert np.allclose(x.positions, y.positions, rtol=0, atol=1e-12)


def test_background_name_bug_warns_and_keeps_the_rest() -> None:
    scene, report = _read_2020("mm3d_model_equal_test")
    cut = [e for e in report if e.code == "background-path-cut"]
    assert len(cut) == 2 and all(e.severity == "warning" for e in cut)
    assert [bg.path for bg in scene.editor.canvas_backgrounds] == [
        ".\\test_rgb_comp.tg", ".\\test_rgba_uncomp.tg"]
    resaved, report2 = _read_2020("mm3d_model_equal_test", "mm3d2020.resave.mm3d")
    assert [e.code for e in report2 if e.code == "background-path-cut"]
    # One background lost and one garbled by the fork's re-save; the rest intact.
    assert len(resaved.editor.canvas_backgrounds) == 1
    assert resaved.vertex_count == scene.vertex_count
    assert len(resaved.skeletal_clips) == 2 and len(resaved.frame_clips) == 2


# -- moving a fork model back to MM3D 1.7 -----------------------------------------------


@pytest.mark.parametrize("folder", FOLDERS)
def test_1_7_output_gives_back_the_1x_original(folder: str, tmp_path) -> None:  # type: ignore[no-untyped-def]
    """The fork loaded the 1.x original with linear keys at its own frames; written as
    1.7 the clips are the original's again: same keys, frames and positions."""
    from mm3d2x.mm3d.write.writer import write_mm3d

    new, _ = _read_2020(folder)
    report = Report()
    out = tmp_path / "back.mm3d"
    write_mm3d(new, out, report)
    back = read_mm3d(out, report=Report())
    old = _read_1x(folder)
    assert back.source.version == "1.7"
    assert [(c.kind, c.name, c.frame_count, c.fps) for _, c in back.clips()] == [
        (c.kind, c.name, c.frame_count, c.fps) for _, c in old.clips()]
    for (_, a), (_, b) in zip(back.clips(), old.clips(), strict=True):
        assert a.playback is Playback.NLERP_LOOP
        if isinstance(b, SkeletalClip):
            assert sorted(a.keys) == sorted(b.keys)
            for j in b.keys:
                for kind in ("rotation", "translation"):
                    ta, tb = getattr(a.keys[j], kind), getattr(b.keys[j], kind)
                    assert np.array_equal(ta.frames, tb.frames)
                    assert np.array_equal(ta.values, tb.values)
        else:
            assert np.array_equal(a.positions, b.positions)
            assert np.array_equal(a.point_positions, b.point_positions)
            assert np.array_equal(a.point_rotations, b.point_rotations)
    codes = {e.code for e in report}
    assert ("slerp-as-nlerp" in codes) == bool(list(new.clips()))
    assert "frame-times-resampled" not in codes and "scale-keys-dropped" not in codes


def test_info_shows_magic_version_and_the_2x_content() -> None:
    from mm3d2x.info import describe, format_text

    scene, report = _read_2020("mm3d_model_equal_test")
    doc = describe(scene, report)
    assert (doc["magic"], doc["version"]) == ("MM3D2020", "2.1")
    assert doc["counts"]["skeletal_clips"] == 2 and doc["counts"]["frame_clips"] == 2
    updown = doc["clips"][0]
    # The fork dropped the frames without keys: 11 frames of a 20-frame clip.
    assert (updown["playback"], updown["frames"], updown["length"]) == ("per-key", 11, 20.0)
    assert updown["uniform_frame_times"] is False and updown["duration"] == 20 / 30
    assert updown["scale_keys"] == 0 and updown["vertex_frames"] is False
    text = format_text(doc)
    assert text.splitlines()[0].endswith("MM3D 2.1 (MM3D2020)")
    assert "per-key interpolation, length 20 frames, uneven frame times" in text
