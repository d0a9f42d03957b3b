"""Materials → UsdPreviewSurface networks, and their textures beside the layer.

Mapping (one Material prim per scene material, plus the shared default material), the
values from :mod:`mm3d2x.materials`: diffuse RGB → ``diffuseColor``, emissive RGB →
``emissiveColor``, shininess → ``roughness``, ``metallic`` 0, ``useSpecularWorkflow`` 0 and
``opacity`` 1: the program never blends with the material's alpha, only with an image's
alpha channel, so a texture's ``a`` output drives ``opacity`` only when the image has
transparent pixels. A texture is a ``UsdUVTexture`` (file ``./textures/NAME``, wrap
modes from the clamp bits, ``scale`` = diffuse RGB because the program modulates the
image by the lit colour) reading ``st`` through a ``UsdPrimvarReader_float2``. All
original values go into the Material's ``customData["mm3d2x"]``.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from pxr import Gf, Sdf

from ...images import ExportImage, texture_image
from ...materials import to_metallic_roughness
from ...report import MM3DError, Report
from ...scene import Material, MaterialShading, Scene, default_material
from ...textures import quoted
from .names import prim_names
from .specs import UNIFORM, Attribute, Author, T

TEXTURE_FOLDER = "textures"


@dataclass
class TextureFile:
    """An image to place beside the layer (or inside the package)."""

    relative_path: str  # "textures/NAME.png"
    image: ExportImage


def collect_textures(scene: Scene, report: Report,
                     folder: str = TEXTURE_FOLDER) -> dict[int, TextureFile]:
    """Load every texture a textured material uses (its file, else the bytes the source
    carried); missing ones are reported and left
    out (their materials are written untextured)."""
    wanted = sorted(
        {
            m.texture
            for m in scene.materials
            if m.shading == MaterialShading.TEXTURED
            and m.texture is not None
            and 0 <= m.texture < len(scene.textures)
        }
    )
    loaded: dict[int, ExportImage] = {}
    for index in wanted:
        tex = scene.textures[index]
        try:
            image = texture_image(tex)
        except (MM3DError, OSError, ValueError) as exc:
            report.warn("texture-unreadable",
                        f"texture {tex.path!r} cannot be read ({exc}); written untextured")
            continue
        if image is None:
            report.warn("texture-missing",
                        f"texture {quoted(tex.path)} not found; its materials are written untextured")
            continue
        loaded[index] = image
    stems = [Path(scene.textures[i].path.replace("\\", "/")).stem or "texture" for i in loaded]
    names = prim_names(stems)
    return {
        index: TextureFile(f"{folder}/{name}{image.suffix}", image)
        for (index, image), name in zip(loaded.items(), names, strict=False)
    }


def _material_custom_data(material: Material, index: int | None, texture_path: str) -> dict:
    return {
        "name": material.name,
        "index": -1 if index is None else int(index),
        "ambient": Gf.Vec4d(*map(float, material.ambient)),
        "diffuse": Gf.Vec4d(*map(float, material.diffuse)),
        "specular": Gf.Vec4d(*map(float, material.specular)),
        "emissive": Gf.Vec4d(*map(float, material.emissive)),
        "shininess": float(material.shininess),
        "shading": int(material.shading),
        "texturePath": texture_path,
        "clampS": bool(material.clamp_s),
        "clampT": bool(material.clamp_t),
    }


def define_shader(author: Author, path: Sdf.Path, shader_id: str) -> Sdf.Path:
    """``def Shader`` with its ``info:id``."""
    author.define(path, "Shader")
    author.attribute(path, "info:id", T.Token, UNIFORM).set(shader_id)
    return path


def shader_input(author: Author, shader: Sdf.Path, name: str,
                 type_name: Sdf.ValueTypeName) -> Attribute:
    return author.attribute(shader, "inputs:" + name, type_name)


def shader_output(author: Author, shader: Sdf.Path, name: str,
                  type_name: Sdf.ValueTypeName) -> Attribute:
    return author.attribute(shader, "outputs:" + name, type_name)


def author_material(
    author: Author,
    path: Sdf.Path,
    material: Material,
    *,
    index: int | None,
    texture: TextureFile | None,
    texture_path: str,
) -> Sdf.Path:
    """Define one Material with its UsdPreviewSurface (and texture nodes)."""
    mat = author.define(path, "Material")
    mat.SetInfo("displayName", material.name)
    author.set_custom_data(path, "mm3d2x", _material_custom_data(material, index, texture_path))
    surface = define_shader(author, path.AppendChild("PreviewSurface"), "UsdPreviewSurface")
    values = to_metallic_roughness(material)
    diffuse = Gf.Vec3f(*values.base_color)
    diffuse_input = shader_input(author, surface, "diffuseColor", T.Color3f)
    diffuse_input.set(diffuse)
    shader_input(author, surface, "emissiveColor", T.Color3f).set(Gf.Vec3f(*values.emissive))
    shader_input(author, surface, "roughness", T.Float).set(values.roughness)
    shader_input(author, surface, "metallic", T.Float).set(values.metallic)
    shader_input(author, surface, "useSpecularWorkflow", T.Int).set(0)
    opacity = shader_input(author, surface, "opacity", T.Float)
    opacity.set(1.0)
    surface_output = author.attribute(path, "outputs:surface", T.Token)
    surface_output.connect(shader_output(author, surface, "surface", T.Token).path)
    if texture is not None:
        reader = define_shader(author, path.AppendChild("StReader"), "UsdPrimvarReader_float2")
        shader_input(author, reader, "varname", T.String).set("st")
        result = shader_output(author, reader, "result", T.Float2)
        tex = define_shader(author, path.AppendChild("DiffuseTexture"), "UsdUVTexture")
        shader_input(author, tex, "file", T.Asset).set(Sdf.AssetPath("./" + texture.relative_path))
        shader_input(author, tex, "st", T.Float2).connect(result.path)
        shader_input(author, tex, "wrapS", T.Token).set("clamp" if material.clamp_s else "repeat")
        shader_input(author, tex, "wrapT", T.Token).set("clamp" if material.clamp_t else "repeat")
        shader_input(author, tex, "sourceColorSpace", T.Token).set("sRGB")
        shader_input(author, tex, "scale", T.Float4).set(
            Gf.Vec4f(diffuse[0], diffuse[1], diffuse[2], 1.0))
        rgb = shader_output(author, tex, "rgb", T.Float3)
        diffuse_input.connect(rgb.path)
        if texture.image.has_transparency:
            opacity.connect(shader_output(author, tex, "a", T.Float).path)
    return path


def author_materials(
    author: Author,
    scope: Sdf.Path,
    scene: Scene,
    textures: dict[int, TextureFile],
    *,
    with_default: bool,
) -> tuple[list[Sdf.Path], Sdf.Path | None]:
    """Every scene material (index order) and, when asked, the default material."""
    default = default_material()
    names = prim_names([m.name or "material" for m in scene.materials]
                       + ([default.name] if with_default else []))
    out: list[Sdf.Path] = []
    for index, (material, name) in enumerate(zip(scene.materials, names, strict=False)):
        tex_index = material.texture
        file = None
        if material.shading == MaterialShading.TEXTURED and tex_index is not None:
            file = textures.get(tex_index)
        stored = ""
        if tex_index is not None and 0 <= tex_index < len(scene.textures):
            stored = scene.textures[tex_index].path
        out.append(author_material(author, scope.AppendChild(name), material, index=index,
                                   texture=file, texture_path=stored))
    default_prim = None
    if with_default:
        default_prim = author_material(author, scope.AppendChild(names[-1]), default,
                                       index=None, texture=None, texture_path="")
    return out, default_prim
