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

from pxr import Gf, Sdf, Usd, UsdShade

from ...images import ExportImage, texture_image
from ...materials import to_metallic_roughness
from ...report import MM3DError, Report
from ...scene import Material, MaterialShading, Scene, default_material
from ...textures import quoted
from .names import prim_names

TEXTURE_FOLDER = "textures"


@dataclass
class TextureFile:
    """An image to place beside the layer (or inside the package)."""

    relative_path: str  # "textures/NAME.png"
    image: ExportImage


def collect_textures(scene: Scene, report: Report) -> dict[int, TextureFile]:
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
        index: TextureFile(f"{TEXTURE_FOLDER}/{name}{image.suffix}", image)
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


def author_material(
    stage: Usd.Stage,
    path: Sdf.Path,
    material: Material,
    *,
    index: int | None,
    texture: TextureFile | None,
    texture_path: str,
) -> UsdShade.Material:
    """Define one Material with its UsdPreviewSurface (and texture nodes)."""
    mat = UsdShade.Material.Define(stage, path)
    mat.GetPrim().SetDisplayName(material.name)
    mat.GetPrim().SetCustomDataByKey("mm3d2x", _material_custom_data(material, index, texture_path))
    surface = UsdShade.Shader.Define(stage, path.AppendChild("PreviewSurface"))
    surface.CreateIdAttr("UsdPreviewSurface")
    values = to_metallic_roughness(material)
    diffuse = Gf.Vec3f(*values.base_color)
    surface.CreateInput("diffuseColor", Sdf.ValueTypeNames.Color3f).Set(diffuse)
    surface.CreateInput("emissiveColor", Sdf.ValueTypeNames.Color3f).Set(Gf.Vec3f(*values.emissive))
    surface.CreateInput("roughness", Sdf.ValueTypeNames.Float).Set(values.roughness)
    surface.CreateInput("metallic", Sdf.ValueTypeNames.Float).Set(values.metallic)
    surface.CreateInput("useSpecularWorkflow", Sdf.ValueTypeNames.Int).Set(0)
    opacity = surface.CreateInput("opacity", Sdf.ValueTypeNames.Float)
    opacity.Set(1.0)
    mat.CreateSurfaceOutput().ConnectToSource(surface.ConnectableAPI(), "surface")
    if texture is not None:
        reader = UsdShade.Shader.Define(stage, path.AppendChild("StReader"))
        reader.CreateIdAttr("UsdPrimvarReader_float2")
        reader.CreateInput("varname", Sdf.ValueTypeNames.String).Set("st")
        reader.CreateOutput("result", Sdf.ValueTypeNames.Float2)
        tex = UsdShade.Shader.Define(stage, path.AppendChild("DiffuseTexture"))
        tex.CreateIdAttr("UsdUVTexture")
        tex.CreateInput("file", Sdf.ValueTypeNames.Asset).Set(Sdf.AssetPath("./" + texture.relative_path))
        tex.CreateInput("st", Sdf.ValueTypeNames.Float2).ConnectToSource(reader.ConnectableAPI(), "result")
        tex.CreateInput("wrapS", Sdf.ValueTypeNames.Token).Set("clamp" if material.clamp_s else "repeat")
        tex.CreateInput("wrapT", Sdf.ValueTypeNames.Token).Set("clamp" if material.clamp_t else "repeat")
        tex.CreateInput("sourceColorSpace", Sdf.ValueTypeNames.Token).Set("sRGB")
        tex.CreateInput("scale", Sdf.ValueTypeNames.Float4).Set(Gf.Vec4f(diffuse[0], diffuse[1], diffuse[2], 1.0))
        tex.CreateOutput("rgb", Sdf.ValueTypeNames.Float3)
        surface.GetInput("diffuseColor").ConnectToSource(tex.ConnectableAPI(), "rgb")
        if texture.image.has_transparency:
            tex.CreateOutput("a", Sdf.ValueTypeNames.Float)
            opacity.ConnectToSource(tex.ConnectableAPI(), "a")
    return mat


def author_materials(
    stage: Usd.Stage,
    scope: Sdf.Path,
    scene: Scene,
    textures: dict[int, TextureFile],
    *,
    with_default: bool,
) -> tuple[list[UsdShade.Material], UsdShade.Material | None]:
    """Every scene material (index order) and, when asked, the default material."""
    default = default_material()
    names = prim_names([m.name or "material" for m in scene.materials]
                       + ([default.name] if with_default else []))
    out: list[UsdShade.Material] = []
    for index, (material, name) in enumerate(zip(scene.materials, names, strict=False)):
        tex_index = material.texture
        file = None
        if material.shading == MaterialShading.TEXTURED and tex_index is not None:
            file = textures.get(tex_index)
        stored = ""
        if tex_index is not None and 0 <= tex_index < len(scene.textures):
            stored = scene.textures[tex_index].path
        out.append(author_material(stage, scope.AppendChild(name), material, index=index,
                                   texture=file, texture_path=stored))
    default_prim = None
    if with_default:
        default_prim = author_material(stage, scope.AppendChild(names[-1]), default,
                                       index=None, texture=None, texture_path="")
    return out, default_prim
