"""The model's triangles as one UsdGeom.Mesh with per-group material subsets.

Every scene vertex is kept (indices stay stable for frame clips); texture coordinates
(``primvars:st``, USD's lower-left origin like ours: no flip) and normals are
face-varying (see :class:`MeshNormals`). Each non-empty group is one GeomSubset of the ``materialBind`` family
bound to its material (the default material when it has none); ungrouped faces form a
subset bound to the default material, which also binds the mesh as a whole.
"""

from __future__ import annotations

import numpy as np
from pxr import Sdf, Usd, UsdGeom, UsdShade, Vt

from ...scene import Scene
from .names import prim_names

MESH_NAME = "Mesh"
UNGROUPED_SUBSET = "ungrouped"


def extent_of(points: np.ndarray) -> Vt.Vec3fArray:
    """Axis-aligned bounds of (N, 3) points as a USD extent."""
    if len(points) == 0:
        return Vt.Vec3fArray.FromNumpy(np.zeros((2, 3), np.float32))
    # UsdGeom's own computation, on the float32 points the attribute stores.
    stored = Vt.Vec3fArray.FromNumpy(np.ascontiguousarray(points, np.float32))
    return UsdGeom.PointBased.ComputeExtent(stored)


def author_mesh(
    stage: Usd.Stage,
    path: Sdf.Path,
    scene: Scene,
    *,
    points: np.ndarray,
    group_materials: list[UsdShade.Material],
    default_material: UsdShade.Material,
) -> UsdGeom.Mesh:
    """Define the mesh: points, topology, st, subsets (normals:
    :class:`MeshNormals`)."""
    mesh = UsdGeom.Mesh.Define(stage, path)
    tri_count = scene.triangle_count
    mesh.CreatePointsAttr().Set(Vt.Vec3fArray.FromNumpy(points.astype(np.float32)))
    mesh.CreateFaceVertexCountsAttr().Set(Vt.IntArray.FromNumpy(np.full(tri_count, 3, np.int32)))
    mesh.CreateFaceVertexIndicesAttr().Set(
        Vt.IntArray.FromNumpy(scene.triangles.reshape(-1).astype(np.int32)))
    mesh.CreateSubdivisionSchemeAttr().Set(UsdGeom.Tokens.none)
    mesh.CreateOrientationAttr().Set(UsdGeom.Tokens.rightHanded)
    mesh.CreateDoubleSidedAttr().Set(False)
    mesh.CreateExtentAttr().Set(extent_of(points))
    st = UsdGeom.PrimvarsAPI(mesh).CreatePrimvar(
        "st", Sdf.ValueTypeNames.TexCoord2fArray, UsdGeom.Tokens.faceVarying)
    uvs = scene.uvs if scene.uvs.shape == (tri_count, 3, 2) else np.zeros((tri_count, 3, 2))
    st.Set(Vt.Vec2fArray.FromNumpy(uvs.reshape(-1, 2).astype(np.float32)))

    binding = UsdShade.MaterialBindingAPI.Apply(mesh.GetPrim())
    binding.Bind(default_material)
    _author_subsets(mesh, scene, binding, group_materials, default_material)
    return mesh


class MeshNormals:
    """The mesh's face-varying normals, rest and (for frame clips) per frame.

    Without frame clips they are the plain ``normals`` attribute. With frame clips they
    are the indexed primvar ``primvars:normals`` (the ``normals`` attribute cannot be
    indexed): a frame's normals are per vertex, so each frame sample holds one value per
    vertex plus the corners' vertex indices — the same index array every frame, which
    usdc stores once — instead of one value per corner; the rest sample holds the
    distinct corner normals and their indices."""

    def __init__(self, mesh: UsdGeom.Mesh, corner_normals: np.ndarray, corners: np.ndarray,
                 *, indexed: bool) -> None:
        rows = np.ascontiguousarray(corner_normals.reshape(-1, 3), np.float32)
        self._corner_vertices = corners
        self._corners: Vt.IntArray | None = None
        self.primvar: UsdGeom.Primvar | None = None
        if indexed:
            values, inverse = np.unique(rows, axis=0, return_inverse=True)
            self.rest_values = Vt.Vec3fArray.FromNumpy(np.ascontiguousarray(values))
            self.rest_indices: Vt.IntArray | None = Vt.IntArray.FromNumpy(
                inverse.reshape(-1).astype(np.int32))
            self.primvar = UsdGeom.PrimvarsAPI(mesh).CreatePrimvar(
                "normals", Sdf.ValueTypeNames.Normal3fArray, UsdGeom.Tokens.faceVarying)
            self.attr = self.primvar.GetAttr()
        else:
            self.rest_values = Vt.Vec3fArray.FromNumpy(rows)
            self.rest_indices = None
            self.attr = mesh.CreateNormalsAttr()
            mesh.SetNormalsInterpolation(UsdGeom.Tokens.faceVarying)
        self.set_rest()

    def set_rest(self, code: float | None = None) -> None:
        """The rest normals, as the default value (``code`` None) or a sample at ``code``."""
        when = Usd.TimeCode.Default() if code is None else Usd.TimeCode(code)
        self.attr.Set(self.rest_values, when)
        if self.primvar is not None:
            self.primvar.SetIndices(self.rest_indices, when)

    @property
    def corners(self) -> Vt.IntArray:
        """Each corner's vertex index (made when a frame first needs it)."""
        if self._corners is None:
            self._corners = Vt.IntArray.FromNumpy(
                np.asarray(self._corner_vertices, np.int32).reshape(-1))
        return self._corners

    def set_frame(self, vertex_normals: np.ndarray, code: float) -> None:
        """A frame's per-vertex normals as the sample at ``code``."""
        values = np.ascontiguousarray(vertex_normals, np.float32)
        if self.primvar is None:
            corner_values = values[self._corner_vertices]
            self.attr.Set(Vt.Vec3fArray.FromNumpy(np.ascontiguousarray(corner_values)), code)
            return
        self.attr.Set(Vt.Vec3fArray.FromNumpy(values), code)
        self.primvar.SetIndices(self.corners, code)

    def clear_default(self) -> None:
        """Drop the default values (inside variants they would override the samples)."""
        self.attr.ClearDefault()
        if self.primvar is not None:
            self.primvar.GetIndicesAttr().ClearDefault()


def _author_subsets(
    mesh: UsdGeom.Mesh,
    scene: Scene,
    binding: UsdShade.MaterialBindingAPI,
    group_materials: list[UsdShade.Material],
    default_material: UsdShade.Material,
) -> None:
    owner = scene.triangle_groups()
    if not scene.groups:
        return
    counts = np.bincount(owner + 1, minlength=len(scene.groups) + 1)
    used = [gi for gi in range(len(scene.groups)) if counts[gi + 1] > 0]
    names = prim_names([scene.groups[gi].name or "group" for gi in used],
                       reserved=[UNGROUPED_SUBSET])
    order = np.argsort(owner, kind="stable")
    bounds = np.concatenate([[0], np.cumsum(counts)])
    for gi, name in zip(used, names, strict=False):
        faces = order[bounds[gi + 1]: bounds[gi + 2]]
        subset = binding.CreateMaterialBindSubset(
            name, Vt.IntArray.FromNumpy(faces.astype(np.int32)), UsdGeom.Tokens.face)
        subset.GetPrim().SetDisplayName(scene.groups[gi].name)
        subset.GetPrim().SetCustomDataByKey("mm3d2x:group", int(gi))
        group = scene.groups[gi]
        material = default_material
        if group.material is not None and 0 <= group.material < len(group_materials):
            material = group_materials[group.material]
        UsdShade.MaterialBindingAPI.Apply(subset.GetPrim()).Bind(material)
    if counts[0] > 0:
        faces = order[: counts[0]]
        subset = binding.CreateMaterialBindSubset(
            UNGROUPED_SUBSET, Vt.IntArray.FromNumpy(faces.astype(np.int32)), UsdGeom.Tokens.face)
        subset.GetPrim().SetCustomDataByKey("mm3d2x:group", -1)
        UsdShade.MaterialBindingAPI.Apply(subset.GetPrim()).Bind(default_material)
    binding.SetMaterialBindSubsetsFamilyType(UsdGeom.Tokens.partition)


def group_table(scene: Scene) -> dict[str, object]:
    """Every group's settings (empty ones too), for the mesh's customData."""
    return {
        f"{gi:04d}": {
            "name": g.name,
            "material": -1 if g.material is None else int(g.material),
            "smoothness": int(g.smoothness),
            "smoothAngle": int(g.smooth_angle),
        }
        for gi, g in enumerate(scene.groups)
    }
