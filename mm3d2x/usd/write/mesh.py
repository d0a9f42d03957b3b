"""The model's triangles as one UsdGeom.Mesh with per-group material subsets.

Every scene vertex is kept (indices stay stable for frame clips); texture coordinates
(``primvars:st``, USD's lower-left origin like ours: no flip) and normals are
face-varying (see :class:`MeshNormals`). Each non-empty group is one GeomSubset of the ``materialBind`` family
bound to its material (the default material when it has none); ungrouped faces form a
subset bound to the default material, which also binds the mesh as a whole.
"""

from __future__ import annotations

import numpy as np
from pxr import Sdf, Vt

from ...scene import Scene
from .names import prim_names
from .specs import UNIFORM, VARYING, Attribute, Author, T

MESH_NAME = "Mesh"
UNGROUPED_SUBSET = "ungrouped"


def extent_of(points: np.ndarray) -> Vt.Vec3fArray:
    """Axis-aligned bounds of (N, 3) points as a USD extent."""
    if len(points) == 0:
        return Vt.Vec3fArray.FromNumpy(np.zeros((2, 3), np.float32))
    # Of the float32 points the attribute stores, as UsdGeom computes it.
    stored = np.asarray(points, np.float32).reshape(-1, 3)
    return Vt.Vec3fArray.FromNumpy(np.stack([stored.min(axis=0), stored.max(axis=0)]))


class MeshPrim:
    """The mesh's path and the attributes clips sample."""

    def __init__(self, author: Author, path: Sdf.Path) -> None:
        self.author, self.path = author, path
        self.points = author.attribute(path, "points", T.Point3fArray)
        self.extent: Attribute | None = None

    def primvar(self, name: str, type_name: Sdf.ValueTypeName, interpolation: str,
                element_size: int | None = None) -> Attribute:
        """``primvars:<name>`` with its interpolation (and element size)."""
        attr = self.author.attribute(self.path, "primvars:" + name, type_name)
        attr.set_info("interpolation", interpolation)
        if element_size is not None:
            attr.set_info("elementSize", element_size)
        return attr


def author_mesh(
    author: Author,
    path: Sdf.Path,
    scene: Scene,
    *,
    points: np.ndarray,
    group_materials: list[Sdf.Path],
    default_material: Sdf.Path,
) -> MeshPrim:
    """Define the mesh: points, topology, st, subsets (normals:
    :class:`MeshNormals`)."""
    author.define(path, "Mesh")
    mesh = MeshPrim(author, path)
    tri_count = scene.triangle_count
    mesh.points.set(Vt.Vec3fArray.FromNumpy(points.astype(np.float32)))
    author.attribute(path, "faceVertexCounts", T.IntArray).set(
        Vt.IntArray.FromNumpy(np.full(tri_count, 3, np.int32)))
    author.attribute(path, "faceVertexIndices", T.IntArray).set(
        Vt.IntArray.FromNumpy(scene.triangles.reshape(-1).astype(np.int32)))
    author.attribute(path, "subdivisionScheme", T.Token, UNIFORM).set("none")
    author.attribute(path, "orientation", T.Token, UNIFORM).set("rightHanded")
    author.attribute(path, "doubleSided", T.Bool, UNIFORM).set(False)
    mesh.extent = author.attribute(path, "extent", T.Float3Array)
    mesh.extent.set(extent_of(points))
    st = mesh.primvar("st", T.TexCoord2fArray, "faceVarying")
    uvs = scene.uvs if scene.uvs.shape == (tri_count, 3, 2) else np.zeros((tri_count, 3, 2))
    st.set(Vt.Vec2fArray.FromNumpy(uvs.reshape(-1, 2).astype(np.float32)))

    author.apply_schema(path, "MaterialBindingAPI")
    author.relationship(path, "material:binding", [default_material])
    _author_subsets(mesh, scene, group_materials, default_material)
    return mesh


class MeshNormals:
    """The mesh's face-varying normals, rest and (for frame clips) per frame.

    Without frame clips they are the plain ``normals`` attribute. With frame clips they
    are the indexed primvar ``primvars:normals`` (the ``normals`` attribute cannot be
    indexed): a frame's normals are per vertex, so each frame sample holds one value per
    vertex plus the corners' vertex indices — the same index array every frame, which
    usdc stores once — instead of one value per corner; the rest sample holds the
    distinct corner normals and their indices."""

    def __init__(self, mesh: MeshPrim, corner_normals: np.ndarray, corners: np.ndarray,
                 *, indexed: bool) -> None:
        rows = np.ascontiguousarray(corner_normals.reshape(-1, 3), np.float32)
        self._corner_vertices = corners
        self._corners: Vt.IntArray | None = None
        self.indices: Attribute | None = None
        if indexed:
            values, inverse = np.unique(rows, axis=0, return_inverse=True)
            self.rest_values = Vt.Vec3fArray.FromNumpy(np.ascontiguousarray(values))
            self.rest_indices: Vt.IntArray | None = Vt.IntArray.FromNumpy(
                inverse.reshape(-1).astype(np.int32))
            self.attr = mesh.primvar("normals", T.Normal3fArray, "faceVarying")
            self.indices = Attribute(mesh.author, mesh.path.AppendProperty(
                "primvars:normals:indices"), T.IntArray, VARYING)
        else:
            self.rest_values = Vt.Vec3fArray.FromNumpy(rows)
            self.rest_indices = None
            self.attr = mesh.author.attribute(mesh.path, "normals", T.Normal3fArray)
            self.attr.set_info("interpolation", "faceVarying")
        self.set_rest()

    @property
    def corners(self) -> Vt.IntArray:
        """Each corner's vertex index (made when a frame first needs it)."""
        if self._corners is None:
            self._corners = Vt.IntArray.FromNumpy(
                np.asarray(self._corner_vertices, np.int32).reshape(-1))
        return self._corners

    def set_rest(self, code: float | None = None) -> None:
        """The rest normals, as the default value (``code`` None) or a sample at ``code``."""
        self.attr.set(self.rest_values, code)
        if self.indices is not None:
            self.indices.set(self.rest_indices, code)

    def set_frame(self, vertex_normals: np.ndarray, code: float) -> None:
        """A frame's per-vertex normals as the sample at ``code``."""
        values = np.ascontiguousarray(vertex_normals, np.float32)
        if self.indices is None:
            corner_values = values[self._corner_vertices]
            self.attr.set(Vt.Vec3fArray.FromNumpy(np.ascontiguousarray(corner_values)), code)
            return
        self.attr.set(Vt.Vec3fArray.FromNumpy(values), code)
        self.indices.set(self.corners, code)

    def clear_default(self) -> None:
        """Drop the default values (inside variants they would override the samples)."""
        self.attr.clear_default()
        if self.indices is not None:
            self.indices.clear_default()


FAMILY_TYPE = "subsetFamily:materialBind:familyType"


def _subset(mesh: MeshPrim, name: str, faces: np.ndarray) -> Sdf.Path:
    """A GeomSubset of the ``materialBind`` family (the family becomes non-overlapping
    when it is first used, as UsdShade makes it)."""
    author, path = mesh.author, mesh.path.AppendChild(name)
    author.define(path, "GeomSubset")
    author.attribute(path, "elementType", T.Token, UNIFORM).set("face")
    author.attribute(path, "indices", T.IntArray).set(Vt.IntArray.FromNumpy(faces.astype(np.int32)))
    author.attribute(path, "familyName", T.Token, UNIFORM).set("materialBind")
    family = author.layer.GetAttributeAtPath(author.map(mesh.path.AppendProperty(FAMILY_TYPE)))
    if not family:
        author.attribute(mesh.path, FAMILY_TYPE, T.Token, UNIFORM).set("nonOverlapping")
    return path


def _author_subsets(
    mesh: MeshPrim,
    scene: Scene,
    group_materials: list[Sdf.Path],
    default_material: Sdf.Path,
) -> None:
    owner = scene.triangle_groups()
    if not scene.groups:
        return
    author = mesh.author
    counts = np.bincount(owner + 1, minlength=len(scene.groups) + 1)
    used = [gi for gi in range(len(scene.groups)) if counts[gi + 1] > 0]
    names = prim_names([scene.groups[gi].name or "group" for gi in used],
                       reserved=[UNGROUPED_SUBSET])
    order = np.argsort(owner, kind="stable")
    bounds = np.concatenate([[0], np.cumsum(counts)])
    for gi, name in zip(used, names, strict=False):
        faces = order[bounds[gi + 1]: bounds[gi + 2]]
        subset = _subset(mesh, name, faces)
        author.prim(subset).SetInfo("displayName", scene.groups[gi].name)
        author.set_custom_data(subset, "mm3d2x:group", int(gi))
        group = scene.groups[gi]
        material = default_material
        if group.material is not None and 0 <= group.material < len(group_materials):
            material = group_materials[group.material]
        author.apply_schema(subset, "MaterialBindingAPI")
        author.relationship(subset, "material:binding", [material])
    if counts[0] > 0:
        faces = order[: counts[0]]
        subset = _subset(mesh, UNGROUPED_SUBSET, faces)
        author.set_custom_data(subset, "mm3d2x:group", -1)
        author.apply_schema(subset, "MaterialBindingAPI")
        author.relationship(subset, "material:binding", [default_material])
    author.attribute(mesh.path, FAMILY_TYPE, T.Token, UNIFORM).set("partition")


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
