"""Inputs for the batch tests: a library of the shared samples in nested folders plus
broken and costly files built here."""

from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np
from conftest import SAMPLE_FILES, SHARED_SAMPLES

import mm3d2x
from mm3d2x.scene import (
    Group,
    Influences,
    Joint,
    JointKeys,
    KeyTrack,
    Material,
    MaterialShading,
    Scene,
    SkeletalClip,
    Texture,
)

#: Good samples copied into the library, folder → where they go (nested on purpose).
LIBRARY_LAYOUT = {
    "ms3d_bird": "animals",
    "cal3d_cally": "people/cally",
    "md2_faerie": "people",
    "md3_teleporter": "props/sci-fi",
    "obj_spider": "animals/bugs",
    "mm3d_model_equal_test": "tests",
}


def copy_sample(folder: str, dest: Path) -> Path:
    """Copy a shared sample's primary file and the textures beside it into ``dest``."""
    src_dir = SHARED_SAMPLES / folder
    assert src_dir.is_dir(), f"missing shared sample folder {src_dir}"
    dest.mkdir(parents=True, exist_ok=True)
    for item in src_dir.iterdir():
        if item.is_file() and item.suffix.lower() in (".mm3d", ".png", ".tga", ".bmp", ".jpg",
                                                      ".jpeg", ".pcx"):
            if item.suffix.lower() == ".mm3d" and item.name != SAMPLE_FILES[folder]:
                continue
            shutil.copy2(item, dest / item.name)
        elif item.is_dir() and item.name.lower() in ("textures", "texture"):
            shutil.copytree(item, dest / item.name, dirs_exist_ok=True)
    return dest / SAMPLE_FILES[folder]


def sample_library(root: Path) -> dict[str, Path]:
    """The samples in nested folders under ``root``: folder name → copied file."""
    return {folder: copy_sample(folder, root / sub) for folder, sub in LIBRARY_LAYOUT.items()}


def truncated_file(path: Path) -> Path:
    data = (SHARED_SAMPLES / "ms3d_bird" / "Bird.mm3d").read_bytes()
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_bytes(data[: len(data) // 2])
    return path


def random_bytes_file(path: Path) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_bytes(np.random.default_rng(12).integers(0, 256, 4096, dtype=np.uint8).tobytes())
    return path


def _triangle_scene(name: str) -> Scene:
    return Scene(name=name, positions=np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0]], float),
                 triangles=np.array([[0, 1, 2]]), uvs=np.zeros((1, 3, 2)))


def slow_file(path: Path, joints: int = 5, frames: int = 30, clips: int = 1000) -> Path:
    """A 300 KB file that takes many seconds to convert in little memory: a thousand
    short skeletal clips."""
    scene = _triangle_scene("slow")
    infl = Influences.empty(3)
    infl.joints[:, 0] = joints - 1
    infl.weights[:, 0] = 1.0
    scene.joints = [Joint(f"j{i}", i - 1, np.zeros(3), np.array([0.0, 0.1, 0.0]))
                    for i in range(joints)]
    scene.vertex_influences = infl
    scene.skeletal_clips = [SkeletalClip(f"clip{c}", fps=30.0, frame_count=frames, loop=False,
                                         keys={i: JointKeys(rotation=KeyTrack(
                                             np.array([0, frames - 1]),
                                             np.array([[0, 0, 0], [0, 0, 0.5]])))
                                               for i in range(joints)})
                            for c in range(clips)]
    path.parent.mkdir(parents=True, exist_ok=True)
    mm3d2x.write(scene, path)
    return path


def textured_file(path: Path, image: Path, name: str = "model") -> Path:
    """One textured triangle whose material uses ``image`` (stored by its file name)."""
    scene = _triangle_scene(name)
    scene.textures = [Texture(image.name, resolved=image)]
    scene.materials = [Material("skin", shading=MaterialShading.TEXTURED, texture=0)]
    scene.groups = [Group("body", np.array([0]), material=0)]
    path.parent.mkdir(parents=True, exist_ok=True)
    mm3d2x.write(scene, path)
    return path


def png(path: Path, size: tuple[int, int], colour: tuple[int, int, int, int]) -> Path:
    from PIL import Image

    path.parent.mkdir(parents=True, exist_ok=True)
    Image.new("RGBA", size, colour).save(path)
    return path


def memory_hungry_file(folder: Path) -> Path:
    """A model whose texture is a 0.7 MB PNG that decodes to 680 MB (169 megapixels, the
    most Pillow opens), taken at once when decoding starts."""
    image = png(folder / "huge.png", (13000, 13000), (200, 30, 30, 128))
    return textured_file(folder / "hungry.mm3d", image, "hungry")
