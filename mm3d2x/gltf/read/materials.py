"""glTF images, textures and materials → scene textures and materials."""

from __future__ import annotations

import urllib.parse
from dataclasses import dataclass

import numpy as np

from ...materials import shininess_from_roughness
from ...naming import file_safe_name
from ...scene import Material, MaterialShading, Texture
from ...textures import find_texture, texture_problem
from ..write.materials import CLAMP_TO_EDGE, DEFAULT_MATERIAL_EXTRA
from .context import ReadContext
from .document import GltfFormatError

_SUFFIX_OF_MIME = {"image/png": ".png", "image/jpeg": ".jpg"}


def _data_uri_mime(uri: object) -> str:
    if isinstance(uri, str) and uri.startswith("data:"):
        return uri[5:].partition(",")[0].split(";", 1)[0]
    return ""


def _sniffed_suffix(data: bytes | None) -> str:
    if data and data.startswith(b"\x89PNG"):
        return ".png"
    if data and data.startswith(b"\xff\xd8\xff"):
        return ".jpg"
    return ""


@dataclass(frozen=True)
class Materials:
    """Scene textures and materials, and how glTF material indices map onto them."""

    textures: list[Texture]
    materials: list[Material]
    defaults: set[int]  # glTF materials standing for MM3D's default (no material)
    scene_index: dict[int, int]  # glTF material → scene material


def read_materials(ctx: ReadContext) -> Materials:
    """One scene texture per glTF image and one material per glTF material (the
    writer's extras first, else from PBR)."""
    textures, texture_of_image = _textures(ctx)
    materials, defaults, scene_index, texture_paths = _materials(ctx, texture_of_image)
    for index, stored in texture_paths.items():
        textures[index].path = stored
    return Materials(textures, materials, defaults, scene_index)


def _textures(ctx: ReadContext) -> tuple[list[Texture], dict[int, int]]:
    """One scene texture per glTF image: external files resolved like MM3D paths,
    images inside the asset carried as bytes."""
    textures: list[Texture] = []
    index_of: dict[int, int] = {}
    for i, img in enumerate(ctx.doc.items("images")):
        uri = img.get("uri")
        if isinstance(uri, str) and not uri.startswith("data:"):
            stored = urllib.parse.unquote(uri)
            lookup = find_texture(stored, ctx.doc.base_dir, ctx.doc.policy,
                                  ctx.options.texture_dir)
            if lookup.path is None:
                refused, message = texture_problem(
                    lookup, "image file", stored, ctx.doc.base_dir, ctx.options.texture_dir)
                if refused:
                    ctx.report.warn("texture-refused", message, section=f"images[{i}]")
                else:
                    ctx.report.warn("texture-missing", message, section=f"images[{i}]")
            textures.append(Texture(stored, lookup.path))
        else:
            textures.append(_embedded_texture(ctx, i, img))
        index_of[i] = len(textures) - 1
    return textures, index_of

def _embedded_texture(ctx: ReadContext, i: int, img: dict) -> Texture:
    """A texture carrying the bytes of an image held in a buffer or a data URI, named
    by the image's name with the suffix of its type."""
    try:
        data, _ = ctx.doc.image_bytes(i)
    except GltfFormatError as exc:
        ctx.report.warn("texture-unreadable",
                        f"embedded image cannot be read ({exc.reason})",
                        section=f"images[{i}]")
        data = None
    mime = str(img.get("mimeType") or _data_uri_mime(img.get("uri")))
    suffix = _SUFFIX_OF_MIME.get(mime) or _sniffed_suffix(data)
    stem = file_safe_name(str(img.get("name") or ""), f"image_{i}")
    if suffix and not stem.lower().endswith(suffix):
        stem += suffix
    return Texture(stem, None, data or None)

def _materials(ctx: ReadContext, texture_of_image: dict[int, int]
               ) -> tuple[list[Material], set[int], dict[int, int], dict[int, str]]:
    """Scene materials (extras first, else from PBR), the default-material indices,
    glTF → scene index, and texture → the path text the source stored."""
    out: list[Material] = []
    defaults: set[int] = set()
    mapping: dict[int, int] = {}
    texture_paths: dict[int, str] = {}
    textures = ctx.doc.items("textures")
    samplers = ctx.doc.items("samplers")
    for i, mat in enumerate(ctx.doc.items("materials")):
        extras = ctx.extras(mat)
        if extras.get(DEFAULT_MATERIAL_EXTRA):
            defaults.add(i)
            continue
        pbr = mat.get("pbrMetallicRoughness", {})
        m = Material(name=str(extras.get("name", mat.get("name", f"material_{i}"))))
        base = np.asarray(pbr.get("baseColorFactor", [1, 1, 1, 1]), np.float64)
        m.diffuse = base.copy()
        m.emissive = np.array(list(mat.get("emissiveFactor", [0, 0, 0])) + [1.0])
        m.shininess = shininess_from_roughness(pbr.get("roughnessFactor", 1.0))
        m.shading = MaterialShading.BLANK
        for key in ("ambient", "diffuse", "specular", "emissive"):
            if key in extras and None not in extras[key]:
                setattr(m, key, np.asarray(extras[key], np.float64))
        if extras.get("shininess") is not None:
            m.shininess = float(extras["shininess"])
        tex_ref = pbr.get("baseColorTexture")
        if tex_ref is not None:
            tex = textures[int(tex_ref["index"])]
            if int(tex_ref.get("texCoord", 0)) != 0:
                ctx.report.info("texcoord-set-other",
                                f"material {m.name!r} uses TEXCOORD_{tex_ref['texCoord']}; "
                                "read with TEXCOORD_0", section=f"materials[{i}]")
            source = tex.get("source")
            if source is not None and int(source) in texture_of_image:
                m.texture = texture_of_image[int(source)]
                m.shading = MaterialShading.TEXTURED
                if "texture_path" in extras:
                    # The source's own path text; keep the file found beside the glTF, if any.
                    texture_paths[m.texture] = str(extras["texture_path"])
            if tex.get("sampler") is not None:
                sampler = samplers[int(tex["sampler"])]
                m.clamp_s = sampler.get("wrapS", 10497) == CLAMP_TO_EDGE
                m.clamp_t = sampler.get("wrapT", 10497) == CLAMP_TO_EDGE
        elif "clamp_s" in extras:
            m.clamp_s, m.clamp_t = bool(extras["clamp_s"]), bool(extras.get("clamp_t"))
        if "shading" in extras:
            m.shading = MaterialShading(int(extras["shading"]))
            if m.shading != MaterialShading.TEXTURED:
                m.texture = None
        mapping[i] = len(out)
        out.append(m)
    return out, defaults, mapping, texture_paths
