"""Scene materials → glTF metallic-roughness materials, textures, samplers, images."""

from __future__ import annotations

import math
import urllib.parse
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ...images import ExportImage, ImageError, texture_image
from ...materials import to_metallic_roughness
from ...naming import gltf_safe_name, unique_file_names, unique_names
from ...report import Report
from ...scene import Material, MaterialShading, Scene, default_material
from ...textures import quoted
from .buffer import GltfBuilder

REPEAT, CLAMP_TO_EDGE, LINEAR = 10497, 33071, 9729

#: Marks the material standing in for "no material" so a reader can tell it apart.
DEFAULT_MATERIAL_EXTRA = "mm3d_default_material"


@dataclass
class ImageFiles:
    """Image files of a ``.gltf`` output: relative name → bytes."""

    files: dict[str, bytes] = field(default_factory=dict)


def finite_list(values: np.ndarray | list[float]) -> list[float | None]:
    """JSON-safe numbers: non-finite values become ``None``."""
    return [float(v) if math.isfinite(float(v)) else None for v in np.asarray(values).ravel()]


def material_extras(mat: Material) -> dict[str, Any]:
    """The fixed-function parameters glTF cannot express, kept for readers."""
    return {
        "name": mat.name,
        "ambient": finite_list(mat.ambient),
        "diffuse": finite_list(mat.diffuse),
        "specular": finite_list(mat.specular),
        "emissive": finite_list(mat.emissive),
        "shininess": float(mat.shininess) if math.isfinite(mat.shininess) else None,
        "shading": int(mat.shading),
    }


class MaterialWriter:
    """Adds materials (and their textures) to a builder; images embedded in the
    buffer (``.glb``) or collected as files beside the output (``.gltf``)."""

    def __init__(self, builder: GltfBuilder, scene: Scene, *, embed: bool,
                 report: Report, texture_folder: str = "") -> None:
        self.b = builder
        #: Folder (relative to the output) of the image files of a ``.gltf``.
        self.texture_folder = texture_folder
        self.scene = scene
        self.embed = embed
        self.report = report
        self.files = ImageFiles()
        self._images: dict[int, tuple[int, ExportImage] | None] = {}
        self._image_of_file: dict[str, int] = {}
        self._samplers: dict[tuple[bool, bool], int] = {}
        self._textures: dict[tuple[int, int], int] = {}
        self._file_names = self._plan_file_names()

    def _plan_file_names(self) -> dict[int, str]:
        stems = []
        for tex in self.scene.textures:
            base = Path(tex.resolved).stem if tex.resolved else Path(
                tex.path.replace("\\", "/")).stem
            stems.append(base or "texture")
        return dict(enumerate(stems))

    def write_all(self, need_default: bool) -> tuple[list[int], int | None]:
        """Every scene material in order, then the default grey one when needed.
        Returns the glTF index of each scene material and of the default."""
        names = unique_names([m.name for m in self.scene.materials] + ["default"],
                             lambda s: gltf_safe_name(s, "material"))
        indices = [self._material(m, names[i]) for i, m in enumerate(self.scene.materials)]
        default = None
        if need_default:
            default = self._material(default_material(), names[-1], is_default=True)
        return indices, default

    def _material(self, mat: Material, name: str, *, is_default: bool = False) -> int:
        values = to_metallic_roughness(mat)
        pbr: dict[str, Any] = {
            "baseColorFactor": [*values.base_color, 1.0],
            "metallicFactor": values.metallic,
            "roughnessFactor": values.roughness,
        }
        out: dict[str, Any] = {"name": name, "pbrMetallicRoughness": pbr}
        if any(values.emissive):
            out["emissiveFactor"] = list(values.emissive)
        extras = material_extras(mat)
        extras["clamp_s"] = bool(mat.clamp_s)
        extras["clamp_t"] = bool(mat.clamp_t)
        if is_default:
            extras[DEFAULT_MATERIAL_EXTRA] = True
        if mat.shading == MaterialShading.TEXTURED:
            tex = self._texture_of(mat)
            if tex is not None:
                tex_index, image = tex
                pbr["baseColorTexture"] = {"index": tex_index}
                if image.has_transparency:
                    out["alphaMode"] = "BLEND"
            if mat.texture is not None and 0 <= mat.texture < len(self.scene.textures):
                extras["texture_path"] = self.scene.textures[mat.texture].path
        out["extras"] = extras
        return self.b.add("materials", out)

    def _texture_of(self, mat: Material) -> tuple[int, ExportImage] | None:
        if mat.texture is None or not (0 <= mat.texture < len(self.scene.textures)):
            self.report.warn("material-no-texture",
                             f"material {mat.name!r} is textured but names no texture; "
                             "written without one")
            return None
        image = self._image(mat.texture)
        if image is None:
            return None
        image_index, data = image
        key = (bool(mat.clamp_s), bool(mat.clamp_t))
        if key not in self._samplers:
            self._samplers[key] = self.b.add("samplers", {
                "magFilter": LINEAR, "minFilter": LINEAR,
                "wrapS": CLAMP_TO_EDGE if key[0] else REPEAT,
                "wrapT": CLAMP_TO_EDGE if key[1] else REPEAT,
            })
        tkey = (image_index, self._samplers[key])
        if tkey not in self._textures:
            self._textures[tkey] = self.b.add("textures",
                                              {"sampler": tkey[1], "source": tkey[0]})
        return self._textures[tkey], data

    def _image(self, index: int) -> tuple[int, ExportImage] | None:
        if index in self._images:
            return self._images[index]
        tex = self.scene.textures[index]
        result: tuple[int, ExportImage] | None = None
        try:
            image = texture_image(tex)
        except ImageError as exc:
            self.report.warn("texture-unreadable",
                             f"texture {tex.path!r} cannot be used ({exc.reason}); "
                             "written without it")
        else:
            if image is None:
                self.report.warn("texture-missing",
                                 f"texture {quoted(tex.path)} not found; its materials are written "
                                 "without a texture")
            else:
                # Textures naming the same file (or carrying the same bytes) share one image.
                key = _image_key(tex.resolved, image)
                if key not in self._image_of_file:
                    self._image_of_file[key] = self._add_image(index, image)
                result = (self._image_of_file[key], image)
        self._images[index] = result
        return result

    def _add_image(self, index: int, image: ExportImage) -> int:
        name = gltf_safe_name(self._file_names[index], "texture")
        entry: dict[str, Any] = {"name": name}
        if self.embed:
            entry["bufferView"] = self.b.add_view(image.data)
            entry["mimeType"] = image.mime_type
        else:
            wanted = self._file_names[index] + image.suffix
            taken = [k.rpartition("/")[2] for k in self.files.files]
            file_name = unique_file_names(taken + [wanted])[-1]
            if self.texture_folder:
                file_name = f"{self.texture_folder}/{file_name}"
            self.files.files[file_name] = image.data
            entry["uri"] = urllib.parse.quote(file_name)
        return self.b.add("images", entry)


def _image_key(resolved: Path | None, image: ExportImage) -> str:
    if resolved is not None and Path(resolved).is_file():
        return "file:" + str(Path(resolved).resolve())
    import hashlib  # embedded images only

    return "data:" + hashlib.sha256(image.data).hexdigest()
