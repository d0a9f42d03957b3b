"""Reading meshes: triangulation, texture coordinates, material subsets, materials."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from pxr import Ar, Gf, Sdf, Usd, UsdGeom, UsdShade

from ...materials import shininess_from_roughness
from ...report import Report
from ...scene import Material, MaterialShading, Texture
from ...textures import missing_texture_message, resolve_texture


def triangulate(counts: np.ndarray, indices: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Fan-triangulate polygons.

    Returns (T, 3) face-corner indices (positions into ``indices``), (T,) source face of
    each triangle, and the mask of faces kept (faces with < 3 corners are dropped).
    """
    counts = np.asarray(counts, np.int64)
    starts = np.concatenate([[0], np.cumsum(counts)[:-1]]) if len(counts) else np.zeros(0, np.int64)
    kept = counts >= 3
    per_face = np.where(kept, counts - 2, 0)
    face_of_tri = np.repeat(np.arange(len(counts)), per_face)
    first_tri = np.concatenate([[0], np.cumsum(per_face)[:-1]]) if len(counts) else np.zeros(0, np.int64)
    k = np.arange(int(per_face.sum())) - np.repeat(first_tri, per_face) + 1
    base = starts[face_of_tri]
    corners = np.stack([base, base + k, base + k + 1], axis=1)
    return corners, face_of_tri, kept


def corner_uvs(mesh: UsdGeom.Mesh, corners: np.ndarray, face_of_tri: np.ndarray,
               vertex_of_corner: np.ndarray, report: Report) -> np.ndarray:
    """(T, 3, 2) texture coordinates per triangle corner (zeros when the mesh has none)."""
    api = UsdGeom.PrimvarsAPI(mesh)
    primvar = api.GetPrimvar("st")
    if not primvar or not primvar.HasValue():
        primvar = next((pv for pv in api.GetPrimvars()
                        if pv.GetTypeName() in (Sdf.ValueTypeNames.TexCoord2fArray,
                                                Sdf.ValueTypeNames.Float2Array)
                        and pv.HasValue()), None)
    out = np.zeros((len(corners), 3, 2))
    if primvar is None:
        return out
    values = primvar.ComputeFlattened(Usd.TimeCode.Default())
    if values is None and primvar.GetAttr().GetNumTimeSamples():
        values = primvar.ComputeFlattened(Usd.TimeCode.EarliestTime())
    if values is None:
        return out
    data = np.asarray(values, np.float64).reshape(-1, 2)
    interp = primvar.GetInterpolation()
    if interp == UsdGeom.Tokens.faceVarying:
        index = corners
    elif interp in (UsdGeom.Tokens.vertex, UsdGeom.Tokens.varying):
        index = vertex_of_corner[corners]
    elif interp == UsdGeom.Tokens.uniform:
        index = np.repeat(face_of_tri[:, None], 3, axis=1)
    else:
        index = np.zeros_like(corners)
    if len(data) == 0 or index.size and index.max() >= len(data):
        report.warn("texcoords-mismatch-dropped", f"{mesh.GetPath()}: texture coordinates do not match the mesh; dropped")
        return out
    return data[index]


def _resolve_asset(asset: Sdf.AssetPath | None, search_dir: Path,
                   extra_dirs: Sequence[Path] = ()) -> tuple[str, Path | None, bytes | None]:
    """The stored text of a texture asset, a file on disk holding it, and its bytes when
    USD resolves it to something that is no file of its own (an image inside a usdz),
    read through USD's asset resolver. Assets USD cannot resolve are looked for like
    MM3D textures: ``search_dir``, then ``extra_dirs``."""
    if asset is None:
        return "", None, None
    stored = asset.path
    resolved = asset.resolvedPath
    if resolved and Path(resolved).is_file():
        return stored, Path(resolved), None
    if resolved:
        data = _asset_bytes(resolved)
        if data is not None:
            return stored, None, data
    return stored, resolve_texture(stored, search_dir, extra_dirs), None


def _asset_bytes(resolved: str) -> bytes | None:
    """The bytes of a resolved asset (``None`` when the resolver cannot open it)."""
    try:
        handle = Ar.GetResolver().OpenAsset(Ar.ResolvedPath(resolved))
        data = bytes(handle.GetBuffer()) if handle else b""
    except (RuntimeError, OSError):  # Tf.ErrorException: a package USD cannot read
        return None
    return data or None


def _input_value(shader: UsdShade.Shader, name: str):  # type: ignore[no-untyped-def]
    inp = shader.GetInput(name)
    if not inp:
        return None, None
    if inp.HasConnectedSource():
        source = inp.GetConnectedSource()
        return inp.Get(), UsdShade.Shader(source[0].GetPrim())
    return inp.Get(), None


@dataclass
class MaterialReader:
    """Turns bound USD materials into scene materials (each once)."""

    search_dir: Path
    report: Report
    extra_dirs: Sequence[Path] = ()
    materials: list[Material] = field(default_factory=list)
    textures: list[Texture] = field(default_factory=list)
    _index: dict[str, int | None] = field(default_factory=dict)
    _texture_index: dict[str, int] = field(default_factory=dict)

    def index_of(self, material: UsdShade.Material | None) -> int | None:
        """Scene material index of a bound material (None: the default material)."""
        if material is None or not material.GetPrim().IsValid():
            return None
        key = str(material.GetPath())
        if key not in self._index:
            self._index[key] = self._convert(material)
        return self._index[key]

    def _texture(self, stored: str, resolved: Path | None, data: bytes | None = None) -> int:
        key = stored or str(resolved)
        if key not in self._texture_index:
            self._texture_index[key] = len(self.textures)
            self.textures.append(Texture(stored, resolved, data))
            if resolved is None and data is None:
                self.report.warn("texture-missing", missing_texture_message(
                    "texture", stored, self.search_dir, self.extra_dirs))
        return self._texture_index[key]

    def _convert(self, material: UsdShade.Material) -> int | None:
        prim = material.GetPrim()
        custom = prim.GetCustomDataByKey("mm3d2x")
        surface = material.ComputeSurfaceSource()[0]
        texture_shader = None
        if surface and surface.GetIdAttr().Get() == "UsdPreviewSurface":
            _, texture_shader = _input_value(surface, "diffuseColor")
        tex_index = None
        clamp_s = clamp_t = False
        if texture_shader is not None and texture_shader.GetIdAttr().Get() == "UsdUVTexture":
            file_input = texture_shader.GetInput("file")
            stored, resolved, data = _resolve_asset(file_input.Get() if file_input else None,
                                              self.search_dir, self.extra_dirs)
            if stored:
                if isinstance(custom, dict) and custom.get("texturePath"):
                    stored = str(custom["texturePath"])
                tex_index = self._texture(stored, resolved, data)
            wrap_s, _ = _input_value(texture_shader, "wrapS")
            wrap_t, _ = _input_value(texture_shader, "wrapT")
            clamp_s, clamp_t = wrap_s == "clamp", wrap_t == "clamp"
        if isinstance(custom, dict) and "diffuse" in custom:
            if int(custom.get("index", 0)) < 0:
                return None  # our shared default material
            mat = Material(
                name=str(custom.get("name", prim.GetName())),
                ambient=np.array(custom["ambient"], np.float64),
                diffuse=np.array(custom["diffuse"], np.float64),
                specular=np.array(custom["specular"], np.float64),
                emissive=np.array(custom["emissive"], np.float64),
                shininess=float(custom["shininess"]),
                shading=MaterialShading(int(custom["shading"])),
                texture=tex_index,
                clamp_s=bool(custom["clampS"]),
                clamp_t=bool(custom["clampT"]),
            )
            if mat.shading == MaterialShading.TEXTURED and tex_index is None and custom.get("texturePath"):
                mat.texture = self._texture(str(custom["texturePath"]), None)
        else:
            mat = self._from_preview_surface(prim, surface, tex_index, clamp_s, clamp_t)
        self.materials.append(mat)
        return len(self.materials) - 1

    def _from_preview_surface(self, prim: Usd.Prim, surface: UsdShade.Shader | None,
                              tex_index: int | None, clamp_s: bool, clamp_t: bool) -> Material:
        mat = Material(name=prim.GetDisplayName() or prim.GetName())
        if surface is None or surface.GetIdAttr().Get() != "UsdPreviewSurface":
            self.report.info("material-unsupported",
                             f"{prim.GetPath()}: not a UsdPreviewSurface; default values used")
            return mat
        diffuse, _ = _input_value(surface, "diffuseColor")
        emissive, _ = _input_value(surface, "emissiveColor")
        roughness, _ = _input_value(surface, "roughness")
        opacity, _ = _input_value(surface, "opacity")
        alpha = float(opacity) if isinstance(opacity, (int, float)) else 1.0
        if diffuse is not None:
            mat.diffuse = np.array([*Gf.Vec3d(diffuse), alpha])
        if emissive is not None:
            mat.emissive = np.array([*Gf.Vec3d(emissive), 1.0])
        mat.shininess = shininess_from_roughness(float(roughness) if roughness is not None else 0.5)
        mat.shading = MaterialShading.TEXTURED if tex_index is not None else MaterialShading.BLANK
        mat.texture = tex_index
        mat.clamp_s, mat.clamp_t = clamp_s, clamp_t
        return mat
