"""Fixed-function ↔ metallic-roughness materials: the shared mapping is exactly
invertible over the program's range, and materials survive a round trip through glTF
and USD from the standard values alone (the extras / customData originals removed)."""

from __future__ import annotations

import json
import struct
from pathlib import Path

import numpy as np
import pytest
from conftest import shared_sample

import mm3d2x
from mm3d2x.materials import (
    ROUGHNESS_MIN,
    roughness_from_shininess,
    shininess_from_roughness,
)
from mm3d2x.scene import Group, Material, Scene


def test_mapping_is_exactly_invertible_over_the_programs_range() -> None:
    for n in np.linspace(0.0, 128.0, 12801):
        assert abs(shininess_from_roughness(roughness_from_shininess(n)) - n) <= 1e-9
    assert roughness_from_shininess(0) == 1.0
    assert roughness_from_shininess(128) == pytest.approx(np.sqrt(2 / 130), abs=1e-15)
    # Outside the range both directions clamp, the same way for every format.
    assert shininess_from_roughness(0.1) == 128.0 and shininess_from_roughness(1.5) == 0.0
    assert roughness_from_shininess(500) == ROUGHNESS_MIN
    assert roughness_from_shininess(float("nan")) == 1.0


def _materials_scene() -> Scene:
    scene, _ = mm3d2x.read(shared_sample("mm3d_model_equal_test"))
    rng = np.random.default_rng(7)
    extra = []
    for i, n in enumerate([0.0, 0.5, 1.0, 17.25, 64.0, 100.0, 127.5, 128.0]):
        diffuse = np.append(rng.random(3).astype(np.float32), 1.0)
        emissive = np.append(rng.random(3).astype(np.float32), 1.0)
        extra.append(Material(f"probe {i}", diffuse=diffuse, emissive=emissive,
                              shininess=float(np.float32(n))))
    # One group per probe material, each over a slice of the triangles.
    scene.materials = extra
    parts = np.array_split(np.arange(scene.triangle_count), len(extra))
    scene.groups = [Group(f"g{k}", part, material=k) for k, part in enumerate(parts)]
    return scene


def _strip_glb_material_extras(path: Path) -> None:
    data = path.read_bytes()
    length = struct.unpack_from("<I", data, 12)[0]
    tree = json.loads(data[20:20 + length])
    for mat in tree.get("materials", []):
        mat.pop("extras", None)
    text = json.dumps(tree).encode()
    text += b" " * (-len(text) % 4)
    rest = data[20 + length:]
    path.write_bytes(struct.pack("<III", 0x46546C67, 2, 12 + 8 + len(text) + len(rest))
                     + struct.pack("<II", len(text), 0x4E4F534A) + text + rest)


def _strip_usd_custom_data(path: Path) -> None:
    from pxr import Usd, UsdShade

    stage = Usd.Stage.Open(str(path))
    for prim in stage.Traverse():
        if prim.IsA(UsdShade.Material):
            prim.ClearCustomDataByKey("mm3d2x")
    stage.GetRootLayer().Save()


def _used(scene: Scene) -> list[Material]:
    return [scene.materials[g.material] for g in scene.groups if g.material is not None]


@pytest.mark.parametrize("ext, strip", [(".glb", _strip_glb_material_extras),
                                        (".usdc", _strip_usd_custom_data)])
def test_round_trip_without_originals(ext: str, strip, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    scene = _materials_scene()
    out = tmp_path / f"m{ext}"
    mm3d2x.write(scene, out)
    strip(out)
    back_path = tmp_path / "back.mm3d"
    mm3d2x.convert(out, back_path)
    back, _ = mm3d2x.read(back_path)
    before, after = _used(scene), _used(back)
    assert len(before) == len(after) and len(before) >= 8
    for a, b in zip(before, after, strict=True):
        assert b.name == a.name or ext == ".usdc"  # USD names come from the prim
        # USD stores roughness as a float: relative 1e-6 of the exponent, absolute below 1.
        assert abs(b.shininess - a.shininess) <= 1e-6 * max(1.0, a.shininess), (a, b)
        for colour in ("diffuse", "emissive"):
            assert np.array_equal(np.float32(getattr(b, colour)[:3]),
                                  np.float32(getattr(a, colour)[:3])), (colour, a, b)
