"""The format-level encodings behind ``--quantize`` and ``--compress draco``:
KHR_mesh_quantization grids and normalised integers, and Draco primitives through
DracoPy (decoded back by DracoPy here; by Google's npm decoder in test_web_delivery)."""

from __future__ import annotations

import importlib.util
import sys

import numpy as np
import pytest
from conftest import require

from mm3d2x.gltf import draco as _draco
from mm3d2x.gltf.read.document import GltfFormatError, parse_gltf
from mm3d2x.gltf.write import quantize as _quantize


def _need_dracopy() -> None:
    require(importlib.util.find_spec("DracoPy") is not None,
            "DracoPy (the draco extra: pip install -e '.[draco]')")


def _random_mesh(n: int = 300, seed: int = 1) -> dict[str, np.ndarray]:
    rng = np.random.default_rng(seed)
    normals = rng.normal(size=(n, 3))
    normals /= np.linalg.norm(normals, axis=1, keepdims=True)
    weights = rng.random((n, 4)).astype(np.float32)
    weights /= weights.sum(axis=1, keepdims=True)
    return {
        "POSITION": (rng.random((n, 3)) * [4.0, 9.0, 2.0] - [1.0, 0.5, 7.0]).astype(np.float32),
        "NORMAL": normals.astype(np.float32),
        "TEXCOORD_0": rng.random((n, 2)).astype(np.float32),
        "JOINTS_0": rng.integers(0, 40, (n, 4)).astype(np.uint8),
        "WEIGHTS_0": weights,
        "_MM3D_VERTEX": np.stack([np.arange(n), np.arange(n) % 3], axis=1).astype(np.uint16),
    }


def _triangles(n: int) -> np.ndarray:
    rng = np.random.default_rng(7)
    return np.stack([rng.permutation(n)[: (n // 3) * 3].reshape(-1, 3) for _ in range(2)]
                    ).reshape(-1, 3)


# -- KHR_mesh_quantization -------------------------------------------------------------

def test_grid_covers_every_point_set_within_half_a_step() -> None:
    rng = np.random.default_rng(3)
    rest = rng.random((500, 3)) * 10 - 5
    frame = rest * 1.7 + [3.0, -2.0, 0.5]
    grid = _quantize.position_grid([rest, frame])
    for points in (rest, frame):
        q = grid.quantize(points)
        assert q.dtype == np.int16
        assert np.abs(q.astype(np.int64)).max() <= _quantize.GRID_LIMIT
        back = grid.dequantize(q)
        assert np.linalg.norm(back - points, axis=1).max() <= grid.max_error
    # The box's widest axis uses the whole signed 16-bit range.
    widest = np.abs(np.concatenate([grid.quantize(rest), grid.quantize(frame)])).max()
    assert widest >= _quantize.GRID_LIMIT - 1
    # The transform a consumer applies (float32 node values) is the one quantised with.
    stored = grid.stored()
    assert np.array_equal(stored.origin, grid.origin) and stored.step == grid.step
    m = grid.matrix()
    q = grid.quantize(frame[:5]).astype(np.float64)
    assert np.allclose((m[:3, :3] @ q.T).T + m[:3, 3], grid.dequantize(q))


def test_grid_of_a_flat_or_empty_model() -> None:
    flat = _quantize.position_grid([np.zeros((4, 3))])
    assert flat.step == 1.0 and np.all(flat.quantize(np.zeros((4, 3))) == 0)
    assert _quantize.position_grid([]).step == 1.0


def test_grid_deltas_are_whole_steps_between_quantised_frames() -> None:
    grid = _quantize.position_grid([np.array([[0.0, 0, 0], [10.0, 10, 10]])])
    base = np.array([[1.0, 2.0, 3.0]])
    frame = np.array([[5.0, 2.0, 1.0]])
    delta = _quantize.grid_deltas(grid, base, frame)
    assert np.array_equal(grid.quantize(base) + delta, grid.quantize(frame))
    assert _quantize.fits_int16(delta)
    assert not _quantize.fits_int16(np.array([40000]))
    assert not _quantize.fits_int16(np.array([-32768]))


def test_normalised_integers_decode_within_half_a_unit() -> None:
    rng = np.random.default_rng(5)
    n = rng.normal(size=(1000, 3))
    n /= np.linalg.norm(n, axis=1, keepdims=True)
    q = _quantize.normalized_int16(n)
    assert q.dtype == np.int16
    assert np.abs(q / 32767.0 - n).max() <= 0.5 / 32767 + 1e-12
    uv = rng.random((1000, 2))
    u = _quantize.normalized_uint16(uv)
    assert u is not None and u.dtype == np.uint16
    assert np.abs(u / 65535.0 - uv).max() <= 0.5 / 65535 + 1e-12
    assert _quantize.normalized_uint16(np.array([[0.5, 1.5]])) is None
    assert _quantize.normalized_uint16(np.array([[-0.1, 0.5]])) is None


def test_rows_are_padded_to_four_bytes() -> None:
    data, stride = _quantize.padded_rows(np.arange(9, dtype=np.int16).reshape(3, 3))
    assert stride == 8 and len(data) == 24
    rows = np.frombuffer(data, np.int16).reshape(3, 4)
    assert np.array_equal(rows[:, :3], np.arange(9).reshape(3, 3)) and not rows[:, 3].any()
    data, stride = _quantize.padded_rows(np.zeros((2, 2), np.uint16))
    assert stride == 4 and len(data) == 8


# -- KHR_draco_mesh_compression ----------------------------------------------------------

def test_draco_primitive_round_trips_within_its_quantisation() -> None:
    _need_dracopy()
    arrays = _random_mesh()
    tris = _triangles(300)
    bits = _draco.DracoBits()
    packed = _draco.encode_primitive(arrays, tris, bits)
    assert sorted(packed.attribute_ids) == sorted(arrays)
    assert len(set(packed.attribute_ids.values())) == len(arrays)
    decoded, faces = _draco.decode_primitive(packed.data, packed.attribute_ids)
    assert np.array_equal(faces, tris)  # the vertex order is kept
    pos = arrays["POSITION"].astype(np.float64)
    err = np.linalg.norm(decoded["POSITION"] - pos, axis=1).max()
    assert err <= bits.position_error(pos)
    assert err > 0  # Draco did quantise: the bound above is not vacuous
    normal_step = 2.0 / (2 ** bits.normal - 1)
    assert np.abs(decoded["NORMAL"] - arrays["NORMAL"]).max() <= 2 * normal_step
    uv_step = 1.0 / (2 ** bits.texcoord - 1)
    assert np.abs(decoded["TEXCOORD_0"] - arrays["TEXCOORD_0"]).max() <= uv_step
    # Generic attributes are lossless.
    for name in ("JOINTS_0", "WEIGHTS_0", "_MM3D_VERTEX"):
        assert np.array_equal(decoded[name].astype(arrays[name].dtype), arrays[name]), name
    assert len(packed.data) < sum(a.nbytes for a in arrays.values()) + tris.size * 2


def test_draco_decoding_refuses_bad_data() -> None:
    _need_dracopy()
    with pytest.raises(ValueError):
        _draco.decode_primitive(b"DRACO\x02\x02garbage", {"POSITION": 0})
    packed = _draco.encode_primitive(_random_mesh(30), _triangles(30), _draco.DracoBits())
    with pytest.raises(ValueError, match="no attribute 99"):
        _draco.decode_primitive(packed.data, {"POSITION": 99})


def test_draco_missing_extra_is_a_usage_error(monkeypatch: pytest.MonkeyPatch) -> None:
    from mm3d2x.report import UsageError

    monkeypatch.setitem(sys.modules, "DracoPy", None)
    with pytest.raises(UsageError, match=r"mm3d2x\[draco\]"):
        _draco.dracopy()


# -- the reader's answers to compressed inputs ----------------------------------------

def _tree(required: list[str]) -> bytes:
    import json

    return json.dumps({"asset": {"version": "2.0"}, "extensionsUsed": required,
                       "extensionsRequired": required}).encode()


def test_reader_refuses_what_it_cannot_decode_naming_the_way_out() -> None:
    with pytest.raises(GltfFormatError, match="EXT_mesh_gpu_instancing.*decompress"):
        parse_gltf(_tree(["EXT_mesh_gpu_instancing"]), None)


def test_reader_needs_meshopt_for_required_meshopt(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setitem(sys.modules, "meshopt", None)
    with pytest.raises(GltfFormatError, match=r"EXT_meshopt_compression.*mm3d2x\[meshopt\]"):
        parse_gltf(_tree(["EXT_meshopt_compression"]), None)


def test_reader_needs_dracopy_for_required_draco(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setitem(sys.modules, "DracoPy", None)
    with pytest.raises(GltfFormatError, match=r"KHR_draco_mesh_compression.*mm3d2x\[draco\]"):
        parse_gltf(_tree(["KHR_draco_mesh_compression"]), None)


def test_quantize_and_draco_exclude_each_other() -> None:
    from mm3d2x.options import Options
    from mm3d2x.report import UsageError

    with pytest.raises(UsageError, match="exclude each other"):
        Options.from_kwargs(quantize=True, compress="draco")
    with pytest.raises(UsageError, match="compress must be"):
        Options.from_kwargs(compress="zip")


# -- EXT_meshopt_compression -----------------------------------------------------------

def _need_meshopt() -> None:
    require(importlib.util.find_spec("meshopt") is not None,
            "meshopt (the meshopt extra: pip install -e '.[meshopt]')")


def _two_view_tree() -> tuple[dict, bytes]:
    rng = np.random.default_rng(2)
    rows = rng.integers(-3000, 3000, (200, 4)).astype(np.int16)  # 8-byte rows
    tris = rng.integers(0, 200, 300).astype(np.uint16)
    small = np.arange(6, dtype=np.uint8)  # 8-bit indices: meshopt's codec takes 16/32
    blob = rows.tobytes() + tris.tobytes() + small.tobytes() + b"\0\0"
    tree = {
        "asset": {"version": "2.0"},
        "buffers": [{"byteLength": len(blob)}],
        "bufferViews": [
            {"buffer": 0, "byteOffset": 0, "byteLength": rows.nbytes, "byteStride": 8},
            {"buffer": 0, "byteOffset": rows.nbytes, "byteLength": tris.nbytes},
            {"buffer": 0, "byteOffset": rows.nbytes + tris.nbytes, "byteLength": 6},
        ],
        "accessors": [
            {"bufferView": 0, "componentType": 5122, "count": 200, "type": "VEC4"},
            {"bufferView": 1, "componentType": 5123, "count": 300, "type": "SCALAR"},
            {"bufferView": 2, "componentType": 5121, "count": 6, "type": "SCALAR"},
        ],
        "meshes": [{"primitives": [{"attributes": {"POSITION": 0}, "indices": 1},
                                   {"attributes": {"POSITION": 0}, "indices": 2}]}],
    }
    return tree, blob


def test_meshopt_views_round_trip_losslessly() -> None:
    import json

    from mm3d2x.gltf import meshopt as _meshopt

    _need_meshopt()
    tree, blob = _two_view_tree()
    original = json.loads(json.dumps(tree))
    pieces, length = _meshopt.compress_document(tree, blob)
    packed = b"".join(pieces)
    assert len(packed) == length == tree["buffers"][0]["byteLength"] and length % 4 == 0
    assert tree["buffers"][1]["extensions"] == {"EXT_meshopt_compression": {"fallback": True}}
    assert tree["extensionsRequired"] == ["EXT_meshopt_compression"]
    views = tree["bufferViews"]
    modes = [v.get("extensions", {}).get("EXT_meshopt_compression", {}).get("mode")
             for v in views]
    assert modes == ["ATTRIBUTES", "TRIANGLES", None]
    for i in (0, 1):
        ext = views[i]["extensions"]["EXT_meshopt_compression"]
        assert views[i]["buffer"] == 1 and views[i]["byteLength"] == original["bufferViews"][i]["byteLength"]
        start = original["bufferViews"][i]["byteOffset"]
        want = blob[start:start + views[i]["byteLength"]]
        assert _meshopt.decode_view(ext, packed) == want
    kept = views[2]
    assert packed[kept["byteOffset"]:kept["byteOffset"] + 6] == bytes(range(6))
    # The reader decodes the views back to the same accessor values.
    doc = parse_gltf(json.dumps(dict(tree, buffers=[
        dict(tree["buffers"][0], uri="data:application/octet-stream;base64,"
             + __import__("base64").b64encode(packed).decode()), tree["buffers"][1]])).encode(),
        None)
    rows = np.frombuffer(blob[:1600], np.int16).reshape(200, 4)
    assert np.array_equal(doc.accessor(0), rows)
    assert np.array_equal(doc.accessor(1), np.frombuffer(blob[1600:2200], np.uint16))


def test_damaged_meshopt_data_is_a_clean_error(tmp_path) -> None:  # type: ignore[no-untyped-def]
    from pathlib import Path

    from conftest import shared_sample

    import mm3d2x
    from mm3d2x.report import MM3DError

    _need_meshopt()
    out = Path(tmp_path) / "m.glb"
    mm3d2x.convert(shared_sample("mm3d_model_equal_test"), out, compress="meshopt")
    data = bytearray(out.read_bytes())
    json_length = int.from_bytes(data[12:16], "little")
    start = 20 + json_length + 8
    for i in range(start + 64, min(len(data), start + 4096)):
        data[i] ^= 0x5A
    out.write_bytes(bytes(data))
    with pytest.raises(MM3DError):
        mm3d2x.read(out)


def test_options_for_another_output_are_reported(tmp_path) -> None:  # type: ignore[no-untyped-def]
    from pathlib import Path

    from conftest import shared_sample

    import mm3d2x

    src = shared_sample("mm3d_model_hidden_test")
    tmp = Path(tmp_path)
    report = mm3d2x.convert(src, tmp / "m.usda", quantize=True, compress="meshopt")
    notes = [str(e) for e in report if e.code == "option-not-applicable"]
    assert len(notes) == 1 and "--quantize, --compress do not apply to .usda" in notes[0]
    report = mm3d2x.convert(src, tmp / "m.glb", usd_frame_normals=False)
    notes = [str(e) for e in report if e.code == "option-not-applicable"]
    assert len(notes) == 1 and "--no-usd-frame-normals does not apply to .glb" in notes[0]
    report = mm3d2x.convert(src, tmp / "m2.glb", quantize=True)
    assert not [e for e in report if e.code == "option-not-applicable"]


def test_draco_counts_must_match_their_accessors(tmp_path) -> None:  # type: ignore[no-untyped-def]
    import json
    import struct
    from pathlib import Path

    from conftest import shared_sample

    import mm3d2x
    from mm3d2x.report import MM3DError

    _need_dracopy()
    out = Path(tmp_path) / "d.glb"
    mm3d2x.convert(shared_sample("ms3d_bird"), out, compress="draco")
    data = out.read_bytes()
    length = struct.unpack_from("<I", data, 12)[0]
    doc = json.loads(data[20:20 + length])
    prim = doc["meshes"][0]["primitives"][0]
    for change in ({"POSITION": 1}, {"indices": 3}):
        broken = json.loads(json.dumps(doc))
        target = broken["meshes"][0]["primitives"][0]
        key = next(iter(change))
        index = target["attributes"][key] if key in target["attributes"] else target[key]
        broken["accessors"][index]["count"] += change[key]
        text = json.dumps(broken).encode()
        text += b" " * (-len(text) % 4)
        rest = data[20 + length:]
        glb = struct.pack("<III", 0x46546C67, 2, 20 + len(text) + len(rest))
        glb += struct.pack("<II", len(text), 0x4E4F534A) + text + rest
        path = Path(tmp_path) / f"broken_{key}.glb"
        path.write_bytes(glb)
        with pytest.raises(MM3DError, match="Draco"):
            mm3d2x.read(path)
    assert prim["extensions"]["KHR_draco_mesh_compression"]["attributes"]


@pytest.mark.slow
@pytest.mark.parametrize("options", [{"quantize": True}, {"compress": "draco"},
                                     {"quantize": True, "compress": "meshopt"}],
                         ids=["quantize", "draco", "quantize-meshopt"])
def test_random_scenes_write_and_read_back(tmp_path_factory, options) -> None:  # type: ignore[no-untyped-def]
    """Any scene: the compressed file reads back with every vertex, each within the
    encoding's quantisation step of the original (relative to the model's extent)."""
    from hypothesis import HealthCheck, given, settings
    from strategies import scenes

    import mm3d2x

    if options.get("compress") == "draco":
        _need_dracopy()
    if options.get("compress") == "meshopt":
        _need_meshopt()

    @settings(max_examples=25, deadline=None,
              suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow])
    @given(scenes(with_editor=False))
    def run(scene: mm3d2x.Scene) -> None:
        folder = tmp_path_factory.mktemp("web")
        mm3d2x.write(scene, folder / "s.glb", **options)
        back, _ = mm3d2x.read(folder / "s.glb")
        if not scene.triangle_count:
            return
        used = np.unique(scene.triangles)
        got = np.asarray(back.positions, np.float64)
        want = np.asarray(scene.positions, np.float64)[used]
        # Every used vertex comes back, in vertex-id order (the file keeps the ids).
        assert got.shape[0] == used.size
        points = [np.asarray(scene.positions, np.float64)]
        points += [np.asarray(c.positions, np.float64).reshape(-1, 3) for c in scene.frame_clips]
        allp = np.concatenate(points)
        allp = allp[np.all(np.isfinite(allp), axis=1)]
        extent = float((allp.max(axis=0) - allp.min(axis=0)).max()) if allp.size else 1.0
        gap = np.abs(got - want).max()
        assert gap <= extent * 2e-5 + 1e-6, gap

    run()
