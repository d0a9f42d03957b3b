"""``mm3d2x preview``: every tile shows the pose the evaluator gives for its clip and
time — its rendered silhouette matches the projection of the posed vertices
(independently rasterised here with Pillow) — and textures land the right way up."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from conftest import require, shared_sample

import mm3d2x
from mm3d2x.cli import main
from mm3d2x.scene import Group, Material, MaterialShading, Scene, Texture

#: Minimum intersection-over-union of rendered and projected silhouette per tile.
MIN_IOU = 0.97
#: A pixel belongs to the model when a channel differs from the background by more.
MASK_THRESHOLD = 6


def _require_renderer() -> None:
    try:
        import moderngl
    except ImportError:
        require(False, "the preview extra (pip install -e '.[preview]')")
        return
    try:
        moderngl.create_context(standalone=True, backend="egl").release()
    except Exception as exc:  # no EGL here
        require(False, f"an offscreen OpenGL context through EGL ({exc})")


@pytest.fixture(scope="module", autouse=True)
def renderer_available() -> None:
    _require_renderer()


def _sheet_pixels(path: Path) -> np.ndarray:
    from PIL import Image

    with Image.open(path) as img:
        assert img.format == "PNG"
        return np.asarray(img.convert("RGB"), dtype=np.int16)


def _projected_mask(positions: np.ndarray, triangles: np.ndarray, view_projection: np.ndarray,
                    size: tuple[int, int]) -> np.ndarray:
    """Silhouette of the triangles under the tile's camera, filled by Pillow at twice the
    resolution; a pixel counts when any of its four sub-pixels is covered, as a
    multisampled pixel shows the model when any of its samples is."""
    from PIL import Image, ImageDraw

    w, h = size
    homogeneous = np.hstack([positions, np.ones((len(positions), 1))]) @ view_projection.T
    ndc = homogeneous[:, :3] / homogeneous[:, 3:4]
    # NDC → window coordinates; Pillow's pixel (i, j) spans [i, i+1) × [j, j+1) like GL's.
    px = (ndc[:, 0] + 1.0) * w
    py = (1.0 - ndc[:, 1]) * h
    mask = Image.new("1", (2 * w, 2 * h), 0)
    draw = ImageDraw.Draw(mask)
    for a, b, c in triangles:
        draw.polygon([(px[a], py[a]), (px[b], py[b]), (px[c], py[c])], fill=1)
    fine = np.asarray(mask, dtype=bool)
    return fine.reshape(h, 2, w, 2).any(axis=(1, 3))


def _pose(scene: Scene, clip_id: str | None, time: float | None) -> np.ndarray:
    if clip_id is None:
        return np.asarray(scene.positions, dtype=np.float64)
    return mm3d2x.vertex_positions(scene, clip_id, float(time or 0.0))


def _iou(a: np.ndarray, b: np.ndarray) -> float:
    union = np.logical_or(a, b).sum()
    return float(np.logical_and(a, b).sum() / union) if union else 1.0


def _tile_ious(scene: Scene, sheet: mm3d2x.preview.PreviewSheet) -> list[tuple[str, float, float]]:
    """(label, IoU with its own pose, IoU with the rest pose) per tile."""
    pixels = _sheet_pixels(sheet.path)
    background = np.array(sheet.background, dtype=np.int16)
    tris = np.asarray(scene.triangles, dtype=np.int64)
    out = []
    for tile in sheet.tiles:
        x, y, w, h = tile.box
        region = pixels[y : y + h, x : x + w]
        rendered = (np.abs(region - background) > MASK_THRESHOLD).any(axis=-1)
        own = _projected_mask(_pose(scene, tile.clip_id, tile.time), tris,
                              tile.view_projection, (w, h))
        rest = _projected_mask(_pose(scene, None, None), tris, tile.view_projection, (w, h))
        assert own.sum() > 0.005 * w * h, f"{tile.label}: model covers too little of the tile"
        out.append((tile.label, _iou(rendered, own), _iou(rendered, rest)))
    return out


@pytest.mark.slow
@pytest.mark.parametrize("folder,clips", [
    ("ms3d_bird", None),
    ("cal3d_cally", None),
    ("mm3d_model_equal_test", None),
    ("md2_faerie", ["run", "frame:attack"]),
    ("md3_teleporter", None),
    ("obj_spider", None),
])
def test_tile_silhouettes_match_posed_vertices(folder: str, clips: list[str] | None,
                                               tmp_path: Path) -> None:
    from mm3d2x.preview import render_preview

    scene, _ = mm3d2x.read(shared_sample(folder))
    sheet = render_preview(scene, tmp_path / "sheet.png", clips=clips, frames=3, size=(512, 512))
    selected = scene.select_clips(clips)
    assert [t.clip_id for t in sheet.tiles[:1]] == [None]
    assert {t.clip_id for t in sheet.tiles[1:]} == {cid for cid, _ in selected}
    for label, iou, _ in _tile_ious(scene, sheet):
        assert iou >= MIN_IOU, f"{folder} {label!r}: IoU {iou:.4f}"


def test_tiles_show_their_own_pose_not_the_rest_pose(tmp_path: Path) -> None:
    """The 'rotate' clips bend the model: tiles there must match their pose and not the
    rest pose (so a renderer drawing the rest mesh everywhere fails)."""
    from mm3d2x.preview import render_preview

    scene, _ = mm3d2x.read(shared_sample("mm3d_model_equal_test"))
    sheet = render_preview(scene, tmp_path / "sheet.png", clips=["skeletal:rotate", "frame:rotate"],
                           frames=3, size=(512, 512))
    bent = [(label, own, rest) for label, own, rest in _tile_ious(scene, sheet)
            if "frame 4 " in label]
    assert len(bent) == 2
    for label, own, rest in bent:
        assert own >= MIN_IOU and rest < 0.7, (label, own, rest)


def _quad_scene(image_path: Path) -> Scene:
    """A unit square in the XY plane facing +Z with a four-colour texture."""
    scene = Scene(name="quad")
    scene.positions = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]], dtype=np.float64)
    scene.triangles = np.array([[0, 1, 2], [0, 2, 3]], dtype=np.int64)
    st = np.array([[0, 0], [1, 0], [1, 1], [0, 1]], dtype=np.float64)
    scene.uvs = st[scene.triangles]
    scene.textures = [Texture(path=image_path.name, resolved=image_path)]
    scene.materials = [Material(name="m", diffuse=np.array([1.0, 1.0, 1.0, 1.0]),
                                shading=MaterialShading.TEXTURED, texture=0)]
    scene.groups = [Group(name="g", triangles=np.array([0, 1]), material=0)]
    return scene


def test_texture_is_upright_and_lit(tmp_path: Path) -> None:
    from PIL import Image

    from mm3d2x.preview import render_preview

    # Image quadrants: top-left red, top-right green, bottom-left blue, bottom-right white.
    img = Image.new("RGB", (64, 64))
    img.paste((255, 0, 0), (0, 0, 32, 32))
    img.paste((0, 255, 0), (32, 0, 64, 32))
    img.paste((0, 0, 255), (0, 32, 32, 64))
    img.paste((255, 255, 255), (32, 32, 64, 64))
    img.save(tmp_path / "quad.png")
    scene = _quad_scene(tmp_path / "quad.png")
    sheet = render_preview(scene, tmp_path / "sheet.png", size=(128, 128))
    pixels = _sheet_pixels(sheet.path)
    tile = sheet.tiles[0]
    x, y, w, h = tile.box
    expected = {(0.25, 0.75): 0, (0.75, 0.75): 1, (0.25, 0.25): 2}  # (s, t) → brightest channel
    for (s, t), channel in expected.items():
        clip = tile.view_projection @ np.array([s, t, 0.0, 1.0])
        col = int((clip[0] + 1) / 2 * w) + x
        row = int((1 - clip[1]) / 2 * h) + y
        colour = pixels[row, col]
        assert int(np.argmax(colour)) == channel and colour[channel] > 80, (s, t, colour)
    white = tile.view_projection @ np.array([0.75, 0.25, 0.0, 1.0])
    colour = pixels[int((1 - white[1]) / 2 * h) + y, int((white[0] + 1) / 2 * w) + x]
    assert colour.min() > 80 and colour.max() - colour.min() < 12, colour


def test_cli_writes_png_and_lists_clips_on_unknown(tmp_path: Path,
                                                   capsys: pytest.CaptureFixture[str]) -> None:
    from PIL import Image

    model = shared_sample("mm3d_model_equal_test")
    out = tmp_path / "sheet.png"
    code = main(["preview", str(model), str(out), "--frames", "2", "--size", "96x64",
                 "--clips", "skeletal_1"])
    assert code == 0, capsys.readouterr().err
    with Image.open(out) as img:
        width, height = img.size
    assert width >= 2 * 96 and height >= 2 * 64
    bad = tmp_path / "bad.png"
    code = main(["preview", str(model), str(bad), "--clips", "nosuch"])
    err = capsys.readouterr().err
    assert code == 2 and not bad.exists()
    assert "nosuch" in err and "skeletal_0" in err and "frame_1" in err and "'rotate'" in err


@pytest.mark.parametrize("args", [
    ["--size", "12x12"], ["--size", "big"], ["--frames", "0"], ["--frames", "65"],
])
def test_cli_bad_arguments_are_usage_errors(args: list[str], tmp_path: Path,
                                            capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "sheet.png"
    code = main(["preview", str(shared_sample("ms3d_bird")), str(out), *args])
    assert code == 2 and not out.exists()
    assert "error" in capsys.readouterr().err


def test_cli_refuses_non_png_output(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "sheet.jpg"
    assert main(["preview", str(shared_sample("ms3d_bird")), str(out)]) == 2
    assert not out.exists() and ".png" in capsys.readouterr().err


def test_up_axis_z_stands_the_model_up(tmp_path: Path) -> None:
    """cally (Z-up) drawn with up_axis="z": every tile matches the turned evaluator's
    pose, and the picture is taller than wide (she stands)."""
    from mm3d2x.orientation import z_up_to_y_up
    from mm3d2x.preview import render_preview

    scene, _ = mm3d2x.read(shared_sample("cal3d_cally"))
    sheet = render_preview(scene, tmp_path / "sheet.png", frames=2, size=(512, 512), up_axis="z")
    for label, iou, _ in _tile_ious(z_up_to_y_up(scene), sheet):
        assert iou >= MIN_IOU, (label, iou)
    pixels = _sheet_pixels(sheet.path)
    x, y, w, h = sheet.tiles[1].box
    mask = (np.abs(pixels[y:y + h, x:x + w] - np.array(sheet.background)) > MASK_THRESHOLD).any(-1)
    rows, cols = np.nonzero(mask)
    assert np.ptp(rows) > 1.5 * np.ptp(cols)
