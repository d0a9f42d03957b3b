"""The MM3D reader against independent references: the decoded tables of the spec
(§12), each sample's MANIFEST (written from the program's own view of the model), and
the program's OBJ export beside each sample (rest geometry and per-corner UVs)."""

from __future__ import annotations

import gzip
import html
import math
import re
import struct
from pathlib import Path

import numpy as np
import pytest
from conftest import (
    SAMPLE_FILES,
    SHARED_SAMPLES,
    mm3d_program,
    read_text_maybe_gz,
    require,
    sample_export,
    shared_file,
    shared_sample,
)

import mm3d2x
from mm3d2x.mm3d.read.reader import read_mm3d
from mm3d2x.report import Report
from mm3d2x.scene import InfluenceKind, MaterialShading, Scene

FOLDERS = sorted(SAMPLE_FILES)


def _read(folder: str) -> tuple[Scene, Report]:
    report = Report()
    scene = read_mm3d(shared_sample(folder), report=report)
    return scene, report


# -- MANIFEST ------------------------------------------------------------------------


def _manifest(folder: str) -> dict:
    """The counts a sample's MANIFEST.md states for its primary file."""
    text = (SHARED_SAMPLES / folder / "MANIFEST.md").read_text(encoding="utf-8")
    primary = text.split("## Primary", 1)[1].split("## Files", 1)[0]
    out: dict = {}
    m = re.search(r"MM3D version (\d+\.\d+), (\d+) bytes", primary)
    out["version"], out["bytes"] = m.group(1), int(m.group(2))
    m = re.search(r"vertices (\d+), triangles (\d+), groups (\d+), materials (\d+), "
                  r"external textures (\d+)", primary)
    out["counts"] = tuple(int(x) for x in m.groups())
    for line in primary.splitlines():
        if line.startswith("- groups:"):
            out["groups"] = [(n.strip(), int(t), int(mat)) for n, t, mat in re.findall(
                r"([^,]+?) \((\d+) tris, material (-?\d+)\)", line[len("- groups:"):])]
        elif line.startswith("- materials:"):
            out["materials"] = line[len("- materials:"):].strip().split(", ")
        elif line.startswith("- texture paths as stored:"):
            out["textures"] = re.findall(r"`([^`]*)`", line)
        elif line.startswith("- joints "):
            out["joints"] = int(line.split()[2])
        elif line.startswith("- points:"):
            out["points"] = [(n.strip(), int(j)) for n, j in
                             re.findall(r"([^,]+?) \(joint (-?\d+)\)", line[9:])]
        elif line.startswith("- weighted influences:"):
            nums = re.match(r"- weighted influences: (\d+) records, (\d+) vertices "
                            r"influenced, at most (\d+) per vertex, (\d+) vertices with "
                            r"more than one, (\d+) points influenced", line)
            out["influences"] = tuple(int(x) for x in nums.groups())
        elif line.startswith("- skeletal animations:"):
            out["skeletal"] = [(n.strip(), int(f), float(fps)) for n, f, fps in re.findall(
                r"([^,]+?) \((\d+) frames @ ([\d.]+) fps\)", line[22:])]
        elif line.startswith("- frame animations:"):
            out["frame"] = [(n.strip(), int(f), float(fps)) for n, f, fps in re.findall(
                r"([^,]+?) \((\d+) frames @ ([\d.]+) fps\)", line[19:])]
        elif line.startswith("- meta data:"):
            out["meta"] = re.findall(r"`([^`]*)`=`([^`]*)`", line)
    return out


@pytest.mark.parametrize("folder", FOLDERS)
def test_manifest_counts(folder: str) -> None:
    scene, _ = _read(folder)
    man = _manifest(folder)
    path = shared_sample(folder)
    assert path.stat().st_size == man["bytes"]
    assert scene.source.version == man["version"]
    assert scene.source.format == "mm3d"
    assert scene.name == path.stem
    assert (scene.vertex_count, scene.triangle_count, len(scene.groups),
            len(scene.materials), len(scene.textures)) == man["counts"]
    assert scene.positions.shape == (man["counts"][0], 3)
    assert scene.uvs.shape == (man["counts"][1], 3, 2)
    if "groups" in man:
        got = [(g.name, len(g.triangles), -1 if g.material is None else g.material)
               for g in scene.groups]
        assert got == man["groups"]
    if "materials" in man:
        assert [m.name for m in scene.materials] == man["materials"]
    assert [t.path for t in scene.textures] == man.get("textures", [])
    assert len(scene.joints) == man.get("joints", 0)
    if "points" in man:
        assert [p.name for p in scene.points] == [n for n, _ in man["points"]]
        assert scene.editor.point_joint_indices.tolist() == [j for _, j in man["points"]]
    else:
        assert scene.points == []
    if "influences" in man:
        records, influenced, most, multi, points = man["influences"]
        wi = next(s for s in scene.source.sections if s.name == "weighted influences")
        assert wi.count == records
        per_vertex = scene.vertex_influences.count_per_object()
        assert int((per_vertex > 0).sum()) == influenced
        assert int(per_vertex.max()) == most
        assert int((per_vertex > 1).sum()) == multi
        assert int((scene.point_influences.count_per_object() > 0).sum()) == points
    assert [(c.name, c.frame_count, c.fps) for c in scene.skeletal_clips] == \
        man.get("skeletal", [])
    assert [(c.name, c.frame_count, c.fps) for c in scene.frame_clips] == man.get("frame", [])
    assert scene.metadata == man.get("meta", [])


@pytest.mark.parametrize("folder", FOLDERS)
def test_section_table_is_consistent(folder: str) -> None:
    scene, _ = _read(folder)
    size = shared_sample(folder).stat().st_size
    sections = scene.source.sections
    assert sections[-1].name == "end of file" and sections[-1].offset == size
    for a, b in zip(sections, sections[1:], strict=False):
        assert a.offset + a.size == b.offset
    declared = scene.source.declared_counts
    assert declared["vertices"] == scene.vertex_count
    assert declared["triangles"] == scene.triangle_count
    assert declared["joints"] == len(scene.joints)
    assert declared["frame_clips"] == len(scene.frame_clips)
    assert declared["skeletal_clips"] == len(scene.skeletal_clips)


# -- the decoded tables of the spec (§12) --------------------------------------------


EQUAL_TEST_TABLE = [  # (type word, offset, count) from spec §12.2
    (0x1001, 126, 2), (0x8001, 168, 24), (0x8021, 514, 36), (0x8026, 1028, 36),
    (0x0101, 2550, 3), (0x0161, 2766, 3), (0x0142, 3021, 3), (0x8121, 3027, 36),
    (0x0191, 4117, 2), (0x8041, 4212, 3), (0x8046, 4432, 24), (0x8061, 4634, 1),
    (0x8106, 4718, 3), (0x8146, 4743, 41), (0x8168, 5204, 1), (0x0301, 5312, 2),
    (0x0321, 6271, 2), (0x0326, 14383, 2), (0x3FFF, 15089, None),
]


def test_model_equal_test_tables() -> None:
    scene, report = _read("mm3d_model_equal_test")
    got = [(s.type_word, s.offset, s.count) for s in scene.source.sections]
    assert got == EQUAL_TEST_TABLE
    assert scene.source.version == "1.5"
    # The external-texture count bug: says 3, holds nothing; stopped by the next offset.
    assert scene.source.declared_counts["textures"] == 3 and scene.textures == []
    assert report.has("texture-count-overstated")
    assert report.has("frame-size-old-writer")  # declared 5857/2353, actual 5777/2321
    assert scene.metadata == [("key_1", "Value A"), ("key_2", "Value B")]
    assert [(g.name, len(g.triangles), g.smoothness, g.material, g.smooth_angle)
            for g in scene.groups] == [("Group1", 12, 255, 0, 48), ("Group2", 12, 255, 1, 35),
                                       ("Group3", 12, 255, 2, 41)]
    for m, name in zip(scene.materials, ["Red", "Green", "Blue"], strict=True):
        assert m.name == name and m.shading == MaterialShading.BLANK
        assert m.texture is None and not m.clamp_s and not m.clamp_t
        assert m.shininess == 1.0 == m.emissive[3]  # the old writer's shininess bug
    assert scene.editor.material_texture_indices.tolist() == [0, 0, 0]
    non_default = (scene.uvs != np.array([[0, 1], [0, 0], [1, 0]])).any(axis=(1, 2))
    assert int(non_default.sum()) == 12
    bg = scene.editor.canvas_backgrounds
    assert [(b.view, b.path) for b in bg] == [(0, ".\\test_rgb_comp.tga"),
                                             (2, ".\\test_rgba_uncomp.tga")]
    assert bg[0].scale == 30.0 and bg[1].scale == pytest.approx(6.81, abs=5e-3)
    assert bg[1].center == pytest.approx([0, 6.295, 0.121], abs=5e-4)
    joints = scene.joints
    assert [(j.name, j.parent) for j in joints] == [("Joint 1", -1), ("Joint 2", 0),
                                                   ("Joint 3", 1)]
    expected_t = [(47.99, 6.20, 0), (-42.60, -0.54, 0), (-43.68, 0.54, 0)]
    for j, t in zip(joints, expected_t, strict=True):
        assert j.translation == pytest.approx(t, abs=5e-3)
        assert np.all(j.rotation == 0)
    (point,) = scene.points
    assert point.name == "Point 1"
    assert scene.editor.point_types.tolist() == [1]
    assert scene.editor.point_joint_indices.tolist() == [2]
    assert point.rotation == pytest.approx([0, -math.pi / 2, 0], abs=1e-6)
    assert point.position == pytest.approx([-82.65, 8.04, 0], abs=5e-3)
    vi = scene.vertex_influences
    sums = np.round(vi.weights.sum(axis=1) * 100).astype(int)
    assert set(sums.tolist()) <= {60, 61, 98, 99}
    assert {60, 61, 98, 99} <= set(sums.tolist())
    used = vi.joints >= 0
    assert (vi.kinds[used] == InfluenceKind.AUTOMATIC).all()
    assert int(used.sum()) == 40
    pi = scene.point_influences
    assert pi.joints[0].tolist() == [2, -1, -1, -1] and pi.kinds[0, 0] == InfluenceKind.AUTOMATIC
    (proj,) = scene.editor.projections
    assert proj.name == "Projection 1" and proj.type == 1
    assert (scene.editor.triangle_projections == -1).all()


def _keys(clip) -> tuple[int, list[int]]:
    frames: set[int] = set()
    total = 0
    for jk in clip.keys.values():
        for track in (jk.rotation, jk.translation):
            total += len(track)
            frames |= set(track.frames.tolist())
            assert (np.diff(track.frames) > 0).all()
            assert track.values.shape == (len(track), 3)
    return total, sorted(frames)


def test_model_equal_test_clips() -> None:
    scene, _ = _read("mm3d_model_equal_test")
    updown, rotate = scene.skeletal_clips
    assert (updown.name, updown.fps, updown.frame_count, updown.loop) == ("updown", 30, 20, False)
    assert (rotate.name, rotate.fps, rotate.frame_count, rotate.loop) == ("rotate", 15, 8, False)
    assert _keys(updown) == (37, [0, 5, *range(11, 20)])
    assert _keys(rotate) == (10, [0, 2, 3, 5])
    f_up, f_rot = scene.frame_clips
    # Declared sizes 5857/2353 vs 5777/2321: read sequentially, both clips intact.
    assert f_up.positions.shape == (20, 24, 3) and f_rot.positions.shape == (8, 24, 3)
    assert f_up.positions.dtype == np.float32
    assert f_up.point_positions.shape == (20, 1, 3) and f_rot.point_rotations.shape == (8, 1, 3)
    assert np.isfinite(f_up.positions).all() and np.isfinite(f_rot.point_positions).all()
    # Both clips start at the rest pose (their first keys are at frame 0 and small).
    assert np.abs(f_up.positions[0] - scene.positions).max() < 1.0


def test_model_equal_test_joint_vertices_match_primary_influence() -> None:
    """Spec §12.2: the joint-vertex record of each vertex is its highest-weight influence
    (ties → higher joint index); decoded here straight from the bytes."""
    path = shared_sample("mm3d_model_equal_test")
    data = path.read_bytes()
    scene, _ = _read("mm3d_model_equal_test")
    rec = np.frombuffer(data, dtype=[("v", "<u4"), ("j", "<i4")], count=24, offset=4432 + 10)
    vi = scene.vertex_influences
    score = np.where(vi.joints >= 0, vi.weights * 1000 + vi.joints, -np.inf)
    primary = vi.joints[np.arange(24), score.argmax(axis=1)]
    assert rec["v"].tolist() == list(range(24))
    assert rec["j"].tolist() == primary.tolist()


def test_model_hidden_test_tables() -> None:
    scene, report = _read("mm3d_model_hidden_test")
    got = [(s.type_word, s.offset, s.count, s.element_size) for s in scene.source.sections]
    assert got == [(0x8001, 42, 296, 14), (0x8021, 4196, 588, 14), (0x8026, 12438, 588, 42),
                   (0x8121, 37144, 588, 30), (0x3FFF, 54794, None, None)]
    assert scene.source.version == "1.5"
    assert int((scene.editor.triangle_flags & 1).sum()) == 64
    assert (scene.editor.vertex_flags == 0).all()
    non_default = (scene.uvs != np.array([[0, 1], [0, 0], [1, 0]])).any(axis=(1, 2))
    assert int(non_default.sum()) == 196
    assert scene.groups == [] and scene.materials == [] and scene.joints == []
    assert report.warnings == []


FORMAT_DOC = Path("/usr/share/doc/mm3d/html/olh_mm3dformat.html")


@pytest.mark.external
def test_format_document_hex_dump() -> None:
    """The example cube of the program's own format document (spec §12.4)."""
    mm3d_program()  # the document is installed with the program
    require(FORMAT_DOC.is_file(), f"the program's format document {FORMAT_DOC}")
    page = FORMAT_DOC.read_text(encoding="utf-8", errors="replace")
    text = html.unescape(re.sub(r"<[^>]+>", "", page))  # the dump is colour-coded
    rows = re.findall(r"^\s*([0-9a-f]{7}): ((?:[0-9a-f]{4} ?){1,8})", text, re.M)
    data = b"".join(bytes.fromhex(hexes.replace(" ", "")) for _, hexes in rows)
    assert len(data) == 416 and data[:8] == b"MISFIT3D"
    report = Report()
    scene = read_mm3d(data, report=report)
    assert scene.source.version == "1.1"
    assert [(s.name, s.offset) for s in scene.source.sections] == [
        ("vertices", 36), ("triangles", 158), ("groups", 336), ("end of file", 416)]
    assert scene.vertex_count == 8 and scene.triangle_count == 12
    assert int(((scene.editor.vertex_flags & 2) != 0).sum()) == 4
    assert np.abs(scene.positions).tolist() == [[1.0] * 3] * 8  # a cube of side 2
    (g,) = scene.groups
    assert (g.name, g.triangles.tolist(), g.smoothness, g.material) == (
        "group name", list(range(12)), 255, None)
    assert report.warnings == []


def test_resaved_file_background_names() -> None:
    """The 1.3.13 re-save cut each background path's last character; the reader
    resynchronises on the element size so the second background is intact."""
    path = shared_file(SHARED_SAMPLES / "mm3d_model_equal_test" / "model_equal_test.resave-gui.mm3d")
    report = Report()
    scene = read_mm3d(path, report=report)
    bg = scene.editor.canvas_backgrounds
    assert [(b.view, b.path) for b in bg] == [(0, ".\\test_rgb_comp.tg"),
                                             (2, ".\\test_rgba_uncomp.tg")]
    assert bg[1].scale == pytest.approx(6.81, abs=5e-3)
    assert report.codes().count("background-path-cut") == 2
    assert scene.source.version == "1.7"
    original, _ = _read("mm3d_model_equal_test")
    assert np.array_equal(scene.positions, original.positions)
    for a, b in zip(scene.frame_clips, original.frame_clips, strict=True):
        assert np.array_equal(a.positions, b.positions)


# -- rest geometry and UVs against the program's OBJ export ---------------------------


def _parse_obj(text: str) -> tuple[np.ndarray, np.ndarray, list[tuple[tuple[int, ...],
                                                                       tuple[int, ...]]]]:
    positions, texcoords, faces = [], [], []
    for line in text.splitlines():
        parts = line.split()
        if not parts:
            continue
        if parts[0] == "v":
            positions.append([float(x) for x in parts[1:4]])
        elif parts[0] == "vt":
            texcoords.append([float(x) for x in parts[1:3]])
        elif parts[0] == "f":
            corners = [c.split("/") for c in parts[1:]]
            faces.append((tuple(int(c[0]) - 1 for c in corners),
                          tuple(int(c[1]) - 1 for c in corners)))
    return np.array(positions), np.array(texcoords), faces


@pytest.mark.parametrize("folder", FOLDERS)
def test_geometry_and_uvs_match_obj_export(folder: str) -> None:
    scene, _ = _read(folder)
    name = SAMPLE_FILES[folder].rsplit(".", 1)[0] + ".obj"
    v, vt, faces = _parse_obj(read_text_maybe_gz(sample_export(folder, name)))
    # The exporter writes every vertex, in order, with 6 significant digits.
    assert v.shape == scene.positions.shape
    assert np.allclose(v, scene.positions, rtol=2e-6, atol=2e-6)
    # One face per triangle (regrouped by group); match faces by their vertex indices.
    assert len(faces) == scene.triangle_count
    by_vertices: dict[tuple[int, ...], list[tuple[int, ...]]] = {}
    for fv, ft in faces:
        by_vertices.setdefault(fv, []).append(ft)
    obj_uv = np.empty_like(scene.uvs)
    for i, tri in enumerate(scene.triangles.tolist()):
        candidates = by_vertices[tuple(tri)]
        obj_uv[i] = vt[list(candidates.pop())]
    # Decided by the data: the program's OBJ keeps MM3D's lower-left origin (t not
    # flipped) — the flipped reading is far off wherever UVs are not symmetric.
    direct = np.abs(obj_uv - scene.uvs).max()
    flipped = np.abs(obj_uv - np.stack([scene.uvs[..., 0], 1 - scene.uvs[..., 1]], -1)).max()
    assert direct < 2e-6
    if scene.triangle_count:
        assert flipped > 1e-3 or direct == flipped


# -- textures ------------------------------------------------------------------------


@pytest.mark.parametrize("folder", FOLDERS)
def test_texture_resolution(folder: str) -> None:
    scene, report = _read(folder)
    base = shared_sample(folder).parent
    missing = []
    for tex in scene.textures:
        if tex.path == ".\\engineflare1.jpg0000":
            assert tex.resolved is None  # the stray suffix of the spider's MTL
            missing.append(tex.path)
            continue
        assert tex.resolved is not None, tex.path
        assert tex.resolved.parent.resolve() == base.resolve()
        assert tex.resolved.name == tex.path.split("\\")[-1]
    assert report.codes().count("texture-missing") == len(missing)
    assert (folder == "obj_spider") == bool(missing)
    for mat, stored in zip(scene.materials, scene.editor.material_texture_indices,
                           strict=True):
        if mat.shading == MaterialShading.TEXTURED:
            assert mat.texture == stored and 0 <= mat.texture < len(scene.textures)
        else:
            assert mat.texture is None


def test_texture_dirs_are_searched(tmp_path: Path) -> None:
    data = shared_sample("ms3d_bird").read_bytes()
    (tmp_path / "tex").mkdir()
    (tmp_path / "tex" / "bird_skin.PNG").write_bytes(b"x")
    report = Report()
    scene = read_mm3d(data, base_dir=tmp_path, texture_dirs=[tmp_path / "tex"], report=report)
    assert scene.textures[0].resolved == tmp_path / "tex" / "bird_skin.PNG"
    assert scene.name == "model" and scene.source.path is None
    scene2 = read_mm3d(data, base_dir=tmp_path, report=(r2 := Report()))
    assert scene2.textures[0].resolved is None and r2.has("texture-missing")


# -- frame clips ---------------------------------------------------------------------


def test_faerie_frame_clips() -> None:
    scene, _ = _read("md2_faerie")
    assert len(scene.frame_clips) == 16
    assert sum(c.frame_count for c in scene.frame_clips) == 198
    for clip in scene.frame_clips:
        assert clip.positions.shape == (clip.frame_count, 366, 3)
        assert clip.fps == 10.0
        assert np.isfinite(clip.positions).all()
        assert clip.point_positions.shape == (clip.frame_count, 0, 3)
    # The rest pose is the first frame of the first clip (the MD2 importer's choice).
    assert np.allclose(scene.frame_clips[0].positions[0], scene.positions, atol=1e-5)


def test_teleporter_frame_clip_and_point() -> None:
    scene, _ = _read("md3_teleporter")
    (clip,) = scene.frame_clips
    assert (clip.name, clip.frame_count, clip.fps) == ("AnimFrames", 42, 15.0)
    assert clip.positions.shape == (42, 730, 3)
    assert clip.point_positions.shape == (42, 1, 3) == clip.point_rotations.shape
    (point,) = scene.points
    assert point.name == "tag_energy"
    assert scene.point_influences.joints.shape == (1, 4)
    assert (scene.point_influences.joints == -1).all()
    assert np.isfinite(clip.point_positions).all()


def _md3_frames(path: Path) -> tuple[np.ndarray, np.ndarray]:
    """Vertex positions (frames, all surfaces' vertices, 3) and tag origins (frames,
    tags, 3) of an MD3 file (vertices are int16 in 1/64 units)."""
    data = path.read_bytes()
    if path.suffix == ".gz":
        data = gzip.decompress(data)
    assert data[:4] == b"IDP3"
    _, frames, tags, surfaces, _, _, tags_at, surfaces_at, _ = struct.unpack_from("<9i", data, 72)
    tag = np.frombuffer(data, dtype=[("name", "S64"), ("origin", "<f4", 3),
                                     ("axis", "<f4", (3, 3))], count=frames * tags,
                        offset=tags_at)
    verts = []
    at = surfaces_at
    for _ in range(surfaces):
        _, s_frames, _, nv, _, _, _, _, xyz_at, end = struct.unpack_from("<10i", data, at + 68)
        assert s_frames == frames
        xyz = np.frombuffer(data, "<i2", s_frames * nv * 4, at + xyz_at).reshape(frames, nv, 4)
        verts.append(xyz[..., :3] / 64.0)
        at += end
    return np.concatenate(verts, axis=1), tag["origin"].reshape(frames, tags, 3)


@pytest.mark.parametrize("folder", ["md3_teleporter", "md2_faerie", "mm3d_model_equal_test"])
def test_frame_clips_match_md3_export(folder: str) -> None:
    """Every MD3 frame is one frame of the frame clips, in order. The exporter maps
    axes (x, y, z) → (z, x, y), quantises to 1/64 and splits vertices at UV seams, so
    each MD3 vertex must lie within 1.5/64 of some vertex of the same frame."""
    scene, _ = _read(folder)
    name = SAMPLE_FILES[folder].rsplit(".", 1)[0] + ".md3"
    md3_verts, md3_tags = _md3_frames(sample_export(folder, name))
    ours = np.concatenate([c.positions for c in scene.frame_clips])[..., [2, 0, 1]]
    assert md3_verts.shape[0] == ours.shape[0] == sum(c.frame_count for c in scene.frame_clips)
    for f in range(ours.shape[0]):
        gap = np.abs(md3_verts[f][:, None, :] - ours[f][None]).max(axis=-1).min(axis=1)
        assert gap.max() <= 1.5 / 64 + 1e-6, f
    if scene.points:
        points = np.concatenate([c.point_positions for c in scene.frame_clips])[..., [2, 0, 1]]
        assert md3_tags.shape == points.shape
        scale = np.abs(scene.positions).max()
        assert np.abs(md3_tags - points).max() < 1e-5 * scale


def _iqe_blends(text: str) -> tuple[np.ndarray, list[dict[int, float]]]:
    positions: list[list[float]] = []
    blends: list[dict[int, float]] = []
    for line in text.splitlines():
        parts = line.split()
        if parts[:1] == ["vp"]:
            positions.append([float(x) for x in parts[1:4]])
            blends.append({})
        elif parts[:1] == ["vb"]:
            blends[-1] = {int(j): float(w) for j, w in zip(parts[1::2], parts[2::2],
                                                           strict=True)}
    return np.array(positions), blends


@pytest.mark.parametrize("folder, name", [("ms3d_bird", "Bird.iqe"),
                                          ("cal3d_cally", "cally.iqe"),
                                          ("mm3d_model_equal_test", "model_equal_test.iqe")])
def test_influences_match_iqe_blends(folder: str, name: str) -> None:
    """The program's IQE export lists each (seam-split) vertex's blend: joints with
    positive weight, normalised by the sum. Y-up becomes Z-up as (x, y, z) → (z, x, y)."""
    scene, _ = _read(folder)
    vp, vb = _iqe_blends(read_text_maybe_gz(sample_export(folder, name)))
    ours = scene.positions[:, [2, 0, 1]]
    vi = scene.vertex_influences
    total = np.where(vi.joints >= 0, vi.weights, 0).sum(axis=1)
    for i in range(len(vp)):
        candidates = np.flatnonzero(np.abs(ours - vp[i]).max(axis=1) < 1e-4 * (
            1 + np.abs(vp[i]).max()))
        assert candidates.size, i
        matches = []
        for c in candidates:
            mine = {int(j): w / total[c] for j, w in zip(vi.joints[c], vi.weights[c],
                                                        strict=True) if j >= 0 and w > 1e-5}
            matches.append(mine.keys() == vb[i].keys() and all(
                abs(mine[j] - vb[i][j]) < 2e-6 for j in mine))
        assert any(matches), (i, vb[i])


def test_api_read_goes_through_reader() -> None:
    path = shared_sample("ms3d_bird")
    scene, report = mm3d2x.read(path)
    assert scene.vertex_count == 142 and len(scene.joints) == 12
    assert report.file == str(path)
    assert scene.source.path == path
