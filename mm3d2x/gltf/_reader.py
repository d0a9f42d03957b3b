"""glTF → scene: reads back everything the writer writes (extras restore what glTF
cannot hold) and ordinary glTF whose content MM3D can hold, reporting the rest."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from .. import anim
from ..naming import file_safe_name
from ..options import Options
from ..report import MM3DError, Report
from ..scene import (
    FrameClip,
    Group,
    InfluenceKind,
    Influences,
    Joint,
    JointKeys,
    KeyTrack,
    Material,
    MaterialShading,
    Point,
    Scene,
    SkeletalClip,
    SourceInfo,
    Texture,
)
from ..textures import resolve_texture
from ._animation import CLIP_KIND
from ._document import GltfFile, GltfFormatError, parse_gltf
from ._materials import CLAMP_TO_EDGE, DEFAULT_MATERIAL_EXTRA, shininess_from_roughness
from ._nodes import (
    animated_trs,
    animation_duration,
    node_order,
    node_parents,
    rest_trs,
    trs_matrices,
    world_matrices,
)
from ._skin import ROLE
from ._writer import VERTEX_ID_ATTRIBUTE, decode_vertex_ids

_KNOWN_ATTRIBUTES = {"POSITION", "NORMAL", "TEXCOORD_0", "JOINTS_0", "WEIGHTS_0",
                     VERTEX_ID_ATTRIBUTE}


def matrix_to_euler_exact(matrices: np.ndarray) -> np.ndarray:
    """(..., 3, 3) rotation → Euler (``R = Rz·Ry·Rx``) that reproduces the matrix.

    :func:`mm3d2x.anim.matrix_to_euler` is the program's formula, which treats pitches
    within ~0.26° of ±90° as gimbal-locked and loses up to that much; here only a
    truly locked matrix (cos pitch < 1e-12) takes the locked branch."""
    m = np.asarray(matrices, np.float64)
    euler = anim.matrix_to_euler(m)
    sp = np.clip(-m[..., 2, 0], -1.0, 1.0)
    cp = np.sqrt(np.clip(1.0 - sp * sp, 0.0, None))
    near = (np.abs(sp) + 1e-5 > 1.0) & (cp > 1e-12)
    if np.any(near):
        rx = np.arctan2(m[..., 2, 1], m[..., 2, 2])
        ry = np.arctan2(sp, cp)
        rz = np.arctan2(m[..., 1, 0], m[..., 0, 0])
        euler = np.where(near[..., None], np.stack([rx, ry, rz], axis=-1), euler)
    return euler


def read_gltf(source: Path | bytes, *, options: Options, report: Report,
              base_dir: Path | None) -> Scene:
    """Parse a glTF asset and translate it into a scene."""
    doc = parse_gltf(source, base_dir)
    try:
        return _SceneReader(doc, options, report).read()
    except MM3DError:
        raise
    except (KeyError, IndexError, TypeError, ValueError, AttributeError) as exc:
        raise GltfFormatError(f"unusable glTF content ({type(exc).__name__}: {exc})",
                              file=doc.name) from exc


@dataclass
class _Instance:
    """One drawn primitive: where its vertices went in the scene's vertex list."""

    node: int
    mesh: int
    primitive: int
    vertex_ids: np.ndarray  # scene vertex of each glTF vertex
    deltas: np.ndarray | None = None  # (K, n, 3) world-space POSITION deltas


@dataclass
class _Geometry:
    positions: np.ndarray
    triangles: np.ndarray
    uvs: np.ndarray
    groups: list[Group]
    influences: Influences
    instances: list[_Instance] = field(default_factory=list)


class _SceneReader:
    def __init__(self, doc: GltfFile, options: Options, report: Report) -> None:
        self.doc = doc
        self.options = options
        self.report = report
        self.tree = doc.tree
        self.nodes = doc.items("nodes")
        asset_extras = self.tree["asset"].get("extras") or {}
        self.asset_extras = asset_extras if isinstance(asset_extras, dict) else {}
        self.own = str(self.asset_extras.get("converter", "")).startswith("mm3d2x")
        self.parents = node_parents(doc)
        self.order = node_order(self.parents)
        self.rest = rest_trs(doc)
        self.rest_local = trs_matrices(self.rest.translation, self.rest.rotation,
                                       self.rest.scale)
        self.rest_world = world_matrices(self.rest_local, self.parents, self.order)
        self.reachable = self._reachable_nodes()

    # -- entry ------------------------------------------------------------------------

    def read(self) -> Scene:
        scene = Scene(name=self._model_name())
        scene.source = SourceInfo(format="glTF", version=str(self.tree["asset"].get("version")),
                                  path=None if self.doc.name == "<bytes>" else Path(self.doc.name))
        scene.textures, texture_of_image = self._textures()
        scene.materials, default_materials, material_map = self._materials(texture_of_image)
        for index, stored in getattr(self, "_texture_paths", {}).items():
            scene.textures[index].path = stored
        self.skin_index = self._chosen_skin()
        self.joint_nodes = self._joint_nodes()
        scene.joints = self._joints()
        geo = self._geometry(scene, material_map, default_materials)
        scene.positions, scene.triangles, scene.uvs = geo.positions, geo.triangles, geo.uvs
        scene.groups = geo.groups
        scene.vertex_influences = geo.influences
        self.point_nodes = self._point_nodes()
        scene.points, scene.point_influences = self._points(len(scene.joints))
        self._clips(scene, geo)
        scene.metadata = self._metadata()
        self._report_unsupported()
        return scene

    # -- helpers ----------------------------------------------------------------------

    def _extras(self, obj: dict[str, Any]) -> dict[str, Any]:
        extras = obj.get("extras")
        return extras if isinstance(extras, dict) and self.own else {}

    def _reachable_nodes(self) -> np.ndarray:
        scenes = self.doc.items("scenes")
        if scenes:
            roots = scenes[int(self.tree.get("scene", 0))].get("nodes", [])
        else:
            roots = [i for i in range(len(self.nodes)) if self.parents[i] < 0]
        mark = np.zeros(len(self.nodes), dtype=bool)
        mark[np.asarray(roots, np.int64)] = True
        for i in self.order:
            if self.parents[i] >= 0 and mark[self.parents[i]]:
                mark[i] = True
        return mark

    def _model_name(self) -> str:
        if "model_name" in self.asset_extras and self.own:
            return str(self.asset_extras["model_name"])
        scenes = self.doc.items("scenes")
        if scenes and scenes[int(self.tree.get("scene", 0))].get("name"):
            return str(scenes[int(self.tree.get("scene", 0))]["name"])
        return Path(self.doc.name).stem if self.doc.name != "<bytes>" else "model"

    def _metadata(self) -> list[tuple[str, str]]:
        if self.own and isinstance(self.asset_extras.get("mm3d_metadata"), list):
            return [(str(k), str(v)) for k, v in self.asset_extras["mm3d_metadata"]]
        asset = self.tree["asset"]
        return [(f"gltf_{k}", str(asset[k])) for k in ("generator", "copyright") if k in asset]

    # -- materials --------------------------------------------------------------------

    def _textures(self) -> tuple[list[Texture], dict[int, int]]:
        textures: list[Texture] = []
        index_of: dict[int, int] = {}
        embedded = 0
        for i, img in enumerate(self.doc.items("images")):
            uri = img.get("uri")
            if isinstance(uri, str) and not uri.startswith("data:"):
                import urllib.parse

                stored = urllib.parse.unquote(uri)
                resolved = resolve_texture(stored, self.doc.base_dir, self.options.texture_dir)
                if resolved is None:
                    self.report.warn("gltf.image_missing", f"image file {stored!r} not found",
                                     section=f"images[{i}]")
                textures.append(Texture(stored, resolved))
            else:
                embedded += 1
                suffix = {"image/png": ".png", "image/jpeg": ".jpg"}.get(
                    str(img.get("mimeType")), "")
                stem = file_safe_name(str(img.get("name") or ""), f"image_{i}")
                if suffix and not stem.lower().endswith(suffix):
                    stem += suffix
                textures.append(Texture(stem, None))
            index_of[i] = len(textures) - 1
        if embedded:
            self.report.info("gltf.embedded_images",
                             f"{embedded} embedded image(s): MM3D refers to image files, so "
                             "these textures are kept by name only (not resolved)")
        return textures, index_of

    def _materials(self, texture_of_image: dict[int, int]
                   ) -> tuple[list[Material], set[int], dict[int, int]]:
        out: list[Material] = []
        defaults: set[int] = set()
        mapping: dict[int, int] = {}
        textures = self.doc.items("textures")
        samplers = self.doc.items("samplers")
        for i, mat in enumerate(self.doc.items("materials")):
            extras = self._extras(mat)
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
                    self.report.info("gltf.texcoord_set",
                                     f"material {m.name!r} uses TEXCOORD_{tex_ref['texCoord']}; "
                                     "read with TEXCOORD_0", section=f"materials[{i}]")
                source = tex.get("source")
                if source is not None and int(source) in texture_of_image:
                    m.texture = texture_of_image[int(source)]
                    m.shading = MaterialShading.TEXTURED
                    if "texture_path" in extras:
                        self._restore_texture_path(m.texture, str(extras["texture_path"]))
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
        return out, defaults, mapping

    def _restore_texture_path(self, texture: int, stored: str) -> None:
        # The source's own path text; keep the file found beside the glTF, if any.
        self._texture_paths = getattr(self, "_texture_paths", {})
        self._texture_paths[texture] = stored

    # -- skeleton ---------------------------------------------------------------------

    def _chosen_skin(self) -> int | None:
        used = [int(self.nodes[i]["skin"]) for i in self.order
                if self.reachable[i] and "skin" in self.nodes[i] and "mesh" in self.nodes[i]]
        if not used:
            return None
        first = used[0]
        others = sorted(set(used) - {first})
        if others:
            self.report.warn("gltf.extra_skins",
                             f"{len(others)} more skin(s) used; MM3D has one skeleton: "
                             "their meshes are read unskinned (rest pose)")
        return first

    def _joint_nodes(self) -> list[int]:
        own = [i for i in range(len(self.nodes)) if self._role(i) == "joint"]
        if own and all("index" in self._extras(self.nodes[j]) for j in own):
            # The writer's joint nodes (a skin may be absent: no vertex weighted).
            return sorted(own, key=lambda j: int(self._extras(self.nodes[j])["index"]))
        if self.skin_index is None:
            return []
        skin = self.doc.items("skins")[self.skin_index]
        nodes = [int(j) for j in skin["joints"]]
        joints = [j for j in nodes if self._role(j) != "rest_root"]
        if self.own and all("index" in self._extras(self.nodes[j]) for j in joints):
            return sorted(joints, key=lambda j: int(self._extras(self.nodes[j])["index"]))
        depth = {j: 0 for j in joints}
        for j in joints:
            p = self.parents[j]
            while p >= 0:
                depth[j] += 1
                p = self.parents[p]
        return sorted(joints, key=lambda j: depth[j])  # parents before children

    def _role(self, node: int) -> str | None:
        return self._extras(self.nodes[node]).get(ROLE)

    def _rigid_world(self, world: np.ndarray, what: str) -> np.ndarray:
        """World matrices with scale removed (MM3D transforms are rigid)."""
        t, q, s = anim.decompose_matrix(world)
        if np.any(np.abs(s - 1.0) > 1e-4):
            self.report.warn("gltf.scaled_joint",
                             f"{what} carry scale; MM3D joints are rigid: scale dropped")
        return anim.compose_matrix(t, q)

    def _joint_parent_index(self) -> np.ndarray:
        slot = {n: k for k, n in enumerate(self.joint_nodes)}
        parents = np.full(len(self.joint_nodes), -1, dtype=np.int64)
        for k, n in enumerate(self.joint_nodes):
            p = self.parents[n]
            while p >= 0 and p not in slot:
                p = self.parents[p]
            parents[k] = slot.get(p, -1) if p >= 0 else -1
        return parents

    def _joints(self) -> list[Joint]:
        if not self.joint_nodes:
            return []
        self.joint_parent = self._joint_parent_index()
        world = self._rigid_world(self.rest_world[self.joint_nodes], "joint rest transforms")
        self.joint_rest_world = world
        parent_world = np.where(self.joint_parent[:, None, None] >= 0,
                                world[np.maximum(self.joint_parent, 0)], np.eye(4))
        local = anim.rigid_inverse(parent_world) @ world
        euler = matrix_to_euler_exact(local[:, :3, :3])
        self.joint_rest_local = local
        joints = []
        for k, n in enumerate(self.joint_nodes):
            extras = self._extras(self.nodes[n])
            name = str(extras.get("name", self.nodes[n].get("name", f"joint_{k}")))
            joints.append(Joint(name, int(self.joint_parent[k]), euler[k].copy(),
                                local[k, :3, 3].copy()))
        return joints

    # -- geometry ---------------------------------------------------------------------

    def _geometry(self, scene: Scene, material_map: dict[int, int],
                  defaults: set[int]) -> _Geometry:
        meshes = self.doc.items("meshes")
        skin_slot_to_joint = self._skin_slots()
        parts = []  # per primitive: dict of arrays
        dropped_attrs: set[str] = set()
        dropped_modes = 0
        unskinned_targets = 0
        for node in self.order:
            n = self.nodes[node]
            if "mesh" not in n or not self.reachable[node]:
                continue
            mesh = meshes[int(n["mesh"])]
            skinned = self.skin_index is not None and n.get("skin") == self.skin_index
            world = self.rest_world[node]
            rigid_joint = -1 if skinned else self._joint_ancestor(node)
            for pi, prim in enumerate(mesh.get("primitives", [])):
                mode = int(prim.get("mode", 4))
                if mode not in (4, 5, 6):
                    dropped_modes += 1
                    continue
                attrs = prim.get("attributes", {})
                dropped_attrs.update(k for k in attrs if k not in _KNOWN_ATTRIBUTES)
                pos = self.doc.accessor(int(attrs["POSITION"])).reshape(-1, 3)
                count = pos.shape[0]
                tris = self._triangles(prim, mode, count)
                uv = (self.doc.accessor(int(attrs["TEXCOORD_0"])).reshape(-1, 2)
                      if "TEXCOORD_0" in attrs else np.zeros((count, 2)))
                world_pos = pos @ world[:3, :3].T + world[:3, 3]
                joints = np.full((count, 4), -1, np.int64)
                weights = np.zeros((count, 4))
                linear = np.broadcast_to(world[:3, :3], (count, 3, 3))
                if skinned and "JOINTS_0" in attrs and "WEIGHTS_0" in attrs:
                    slots = self.doc.accessor(int(attrs["JOINTS_0"])).reshape(-1, 4)
                    weights = self.doc.accessor(int(attrs["WEIGHTS_0"])).reshape(-1, 4).copy()
                    if not self.bind_in_node_space:
                        world_pos, linear = self._bind_positions(pos, slots, weights, world)
                    joints = skin_slot_to_joint[np.clip(slots, 0, len(skin_slot_to_joint) - 1)]
                    weights[joints < 0] = 0.0
                    joints[weights <= 0] = -1
                    weights[joints < 0] = 0.0
                    if "JOINTS_1" in attrs:
                        self.report.warn("gltf.influences_dropped",
                                         "JOINTS_1/WEIGHTS_1 dropped: MM3D keeps 4 influences "
                                         "per vertex", section=f"meshes[{n['mesh']}]")
                elif rigid_joint >= 0:
                    joints[:, 0] = rigid_joint
                    weights[:, 0] = 1.0
                deltas = None
                targets = prim.get("targets") or []
                if targets:
                    deltas = np.stack([
                        np.einsum("vab,vb->va", linear,
                                  self.doc.accessor(int(t["POSITION"])).reshape(-1, 3))
                        if "POSITION" in t else np.zeros((count, 3)) for t in targets])
                ids = (decode_vertex_ids(self.doc.accessor(int(attrs[VERTEX_ID_ATTRIBUTE])))
                       if VERTEX_ID_ATTRIBUTE in attrs and self.own else None)
                material = prim.get("material")
                parts.append(dict(node=node, mesh=int(n["mesh"]), prim=pi, pos=world_pos,
                                  tris=tris, uv=uv, joints=joints, weights=weights,
                                  deltas=deltas, ids=ids, material=material,
                                  extras=self._extras(prim), mesh_name=mesh.get("name"),
                                  node_name=n.get("name"), n_prims=len(mesh["primitives"])))
                if deltas is not None and not skinned:
                    unskinned_targets += 1
        if dropped_modes:
            self.report.warn("gltf.primitives_dropped",
                             f"{dropped_modes} point/line primitive(s) dropped (MM3D holds "
                             "triangles only)")
        dropped_attrs.discard("TANGENT")
        if dropped_attrs:
            self.report.info("gltf.attributes_dropped",
                             "vertex attributes MM3D cannot hold dropped: "
                             + ", ".join(sorted(dropped_attrs)))
        if parts and not self.own:
            self.report.info("gltf.normals_recomputed",
                             "normals are not stored in MM3D; they are recomputed")
        return self._assemble_geometry(scene, parts, material_map, defaults)

    def _bind_positions(self, pos: np.ndarray, slots: np.ndarray, weights: np.ndarray,
                        node_world: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Skinned vertices where the skin puts them at the rest pose, and the
        per-vertex linear map (for morph deltas)."""
        bm = self.bind_matrices
        w = np.where((slots >= 0) & (slots < bm.shape[0]), np.maximum(weights, 0.0), 0.0)
        total = w.sum(axis=1, keepdims=True)
        w = np.where(total > 0, w / np.where(total > 0, total, 1.0), 0.0)
        mats = np.einsum("vk,vkab->vab", w, bm[np.clip(slots, 0, bm.shape[0] - 1)])
        none = total[:, 0] <= 0
        mats[none] = node_world
        out = np.einsum("vab,vb->va", mats[:, :3, :3], pos) + mats[:, :3, 3]
        return out, mats[:, :3, :3]

    def _skin_slots(self) -> np.ndarray:
        if self.skin_index is None:
            return np.full(1, -1, np.int64)
        skin = self.doc.items("skins")[self.skin_index]
        index = {n: k for k, n in enumerate(self.joint_nodes)}
        slots = np.array([index.get(int(j), -1) for j in skin["joints"]], np.int64)
        self._check_ibms(skin)
        return slots

    def _check_ibms(self, skin: dict[str, Any]) -> None:
        """Bind matrices ``world_j · IBM_j`` per skin slot: the transform each joint
        applies to the mesh data at the rest pose. They agree (one common matrix) for
        files whose inverse bind matrices match the node rest pose."""
        joints = [int(j) for j in skin["joints"]]
        if "inverseBindMatrices" in skin:
            ibm = self.doc.accessor(int(skin["inverseBindMatrices"])).reshape(-1, 4, 4)
            ibm = np.swapaxes(ibm, -1, -2)[: len(joints)]
        else:
            ibm = np.repeat(np.eye(4)[None], len(joints), axis=0)
        self.bind_matrices = self.rest_world[joints] @ ibm
        size = max(1.0, float(np.abs(self.rest_world[joints][:, :3, 3]).max(initial=0.0)))
        spread = np.max(np.abs(self.bind_matrices - self.bind_matrices[:1]), axis=(1, 2))
        if np.any(spread > 1e-4 * size):
            self.report.warn("gltf.ibm_mismatch",
                             f"{int((spread > 1e-4 * size).sum())} inverse bind matrice(s) "
                             "disagree with the joints' rest transforms; the rest shape is "
                             "the skin's rest-pose result, animation may differ slightly",
                             section=f"skins[{self.skin_index}]")
        mesh_nodes = [i for i, n in enumerate(self.nodes)
                      if n.get("skin") == self.skin_index and "mesh" in n]
        # Files binding in the mesh node's own space (the common case) keep the node
        # transform exactly; others follow the skin's rest-pose result.
        self.bind_in_node_space = bool(np.all(spread <= 1e-4 * size)) and all(
            np.max(np.abs(self.bind_matrices[0] - self.rest_world[m])) <= 1e-4 * size
            for m in mesh_nodes)
        if mesh_nodes and not self.bind_in_node_space:
            self.report.info("gltf.bind_space",
                             "the skin binds the mesh in a space other than its node's "
                             "transform; rest geometry follows the skin, as renderers draw it",
                             section=f"skins[{self.skin_index}]")

    def _joint_ancestor(self, node: int) -> int:
        slot = {n: k for k, n in enumerate(self.joint_nodes)}
        p = self.parents[node]
        while p >= 0:
            if p in slot:
                return slot[p]
            p = self.parents[p]
        return -1

    def _triangles(self, prim: dict[str, Any], mode: int, count: int) -> np.ndarray:
        idx = (self.doc.accessor(int(prim["indices"])).astype(np.int64).reshape(-1)
               if "indices" in prim else np.arange(count, dtype=np.int64))
        if idx.size and (idx.min() < 0 or idx.max() >= count):
            raise GltfFormatError("index out of range", file=self.doc.name,
                                  section="meshes (indices)")
        if mode == 4:
            return idx[: idx.size // 3 * 3].reshape(-1, 3)
        k = np.arange(max(idx.size - 2, 0))
        if mode == 5:  # strip: alternate winding
            a, b, c = idx[k], idx[k + 1], idx[k + 2]
            odd = (k % 2) == 1
            a, b = np.where(odd, b, a), np.where(odd, a, b)
        else:  # fan
            a, b, c = np.full(k.shape, idx[0] if idx.size else 0), idx[k + 1], idx[k + 2]
        return np.stack([a, b, c], axis=1)

    def _assemble_geometry(self, scene: Scene, parts: list[dict[str, Any]],
                           material_map: dict[int, int], defaults: set[int]) -> _Geometry:
        if not parts:
            return _Geometry(np.zeros((0, 3)), np.zeros((0, 3), np.int64), np.zeros((0, 3, 2)),
                             [], Influences.empty(0))
        pos = np.concatenate([p["pos"] for p in parts])
        joints = np.concatenate([p["joints"] for p in parts])
        weights = np.concatenate([p["weights"] for p in parts])
        counts = np.array([p["pos"].shape[0] for p in parts])
        starts = np.concatenate([[0], np.cumsum(counts)[:-1]])
        if all(p["ids"] is not None for p in parts):
            raw_ids = np.concatenate([p["ids"] for p in parts])
            used, first, vid = np.unique(raw_ids, return_index=True, return_inverse=True)
        else:
            # Weld identical vertices; morph-animated ones are never merged.
            part_of = np.repeat(np.arange(len(parts)), counts)
            local = np.arange(pos.shape[0]) - np.repeat(starts, counts)
            has_targets = np.array([p["deltas"] is not None for p in parts])[part_of]
            key = np.zeros(pos.shape[0], dtype=[("p", "<i8"), ("l", "<i8"), ("x", "<f8", 3),
                                                 ("j", "<i8", 4), ("w", "<f8", 4)])
            key["p"] = np.where(has_targets, part_of, -1)
            key["l"] = np.where(has_targets, local, -1)
            key["x"] = pos + 0.0
            key["j"] = joints
            key["w"] = weights + 0.0
            packed = key.view(np.dtype((np.void, key.dtype.itemsize)))
            _, first, vid = np.unique(packed, return_index=True, return_inverse=True)
            # Keep first-appearance order.
            rank = np.empty(first.shape[0], np.int64)
            order = np.argsort(first, kind="stable")
            rank[order] = np.arange(first.shape[0])
            first = first[order]
            vid = rank[vid.reshape(-1)]
        vid = vid.reshape(-1)
        positions = pos[first]
        infl = Influences.empty(positions.shape[0])
        infl.joints[:] = joints[first]
        infl.weights[:] = weights[first]
        infl.kinds[:] = int(InfluenceKind.CUSTOM)
        if not self.joint_nodes:
            infl = Influences.empty(positions.shape[0])

        tri_list, uv_list, groups, instances = [], [], [], []
        own_groups = self._own_groups(parts)
        group_tris: dict[int, list[np.ndarray]] = {}
        tri_base = 0
        for k, p in enumerate(parts):
            gl = starts[k] + p["tris"]
            tri_list.append(vid[gl])
            uv = p["uv"][p["tris"]]
            uv_list.append(np.stack([uv[..., 0], 1.0 - uv[..., 1]], axis=-1))
            rows = np.arange(tri_base, tri_base + p["tris"].shape[0])
            tri_base += p["tris"].shape[0]
            instances.append(_Instance(p["node"], p["mesh"], p["prim"],
                                       vid[starts[k]:starts[k] + counts[k]], p["deltas"]))
            if own_groups is not None:
                g = int(p["extras"].get("group", -1))
                if g >= 0:
                    group_tris.setdefault(g, []).append(rows)
                continue
            mat = p["material"]
            material = None if mat is None or int(mat) in defaults else material_map.get(int(mat))
            name = p["mesh_name"] or p["node_name"] or f"mesh_{p['mesh']}"
            if p["n_prims"] > 1:
                name = f"{name}_{p['prim']}"
            groups.append(Group(str(name), rows, material=material))
        if own_groups is not None:
            for gi, g in enumerate(own_groups):
                tris = np.concatenate(group_tris.get(gi, [np.zeros(0, np.int64)]))
                groups.append(Group(str(g.get("name", "")), np.sort(tris).astype(np.int64),
                                    material=g.get("material"),
                                    smoothness=int(g.get("smoothness", 255)),
                                    smooth_angle=int(g.get("smooth_angle", 89))))
        triangles = np.concatenate(tri_list).astype(np.int64)
        uvs = np.concatenate(uv_list)
        return _Geometry(positions, triangles, uvs, groups, infl, instances)

    def _own_groups(self, parts: list[dict[str, Any]]) -> list[dict[str, Any]] | None:
        if not self.own:
            return None
        nodes = {p["node"] for p in parts}
        for n in nodes:
            groups = self._extras(self.nodes[n]).get("groups")
            if isinstance(groups, list):
                return groups
        return None

    # -- points -----------------------------------------------------------------------

    def _point_nodes(self) -> list[int]:
        pts = [i for i in range(len(self.nodes)) if self.reachable[i]
               and self._role(i) == "point"]
        return sorted(pts, key=lambda i: int(self._extras(self.nodes[i]).get("index", 0)))

    def _points(self, joint_count: int) -> tuple[list[Point], Influences]:
        points, infl = [], Influences.empty(len(self.point_nodes))
        world = self.rest_world[self.point_nodes] if self.point_nodes else np.zeros((0, 4, 4))
        euler = matrix_to_euler_exact(world[:, :3, :3]) if len(world) else np.zeros((0, 3))
        for k, n in enumerate(self.point_nodes):
            extras = self._extras(self.nodes[n])
            points.append(Point(str(extras.get("name", self.nodes[n].get("name", ""))),
                                euler[k].copy(), world[k, :3, 3].copy()))
            for slot, (j, w, kind) in enumerate(extras.get("influences", [])[:4]):
                if 0 <= int(j) < joint_count:
                    infl.joints[k, slot] = int(j)
                    infl.weights[k, slot] = float(w)
                    infl.kinds[k, slot] = int(kind)
        return points, infl

    # -- clips ------------------------------------------------------------------------

    def _clips(self, scene: Scene, geo: _Geometry) -> None:
        joint_set = set(self.joint_nodes)
        affects_joint = np.zeros(len(self.nodes), dtype=bool)
        # A node affects joints when it is a joint or an ancestor of one.
        for j in joint_set:
            p = j
            while p >= 0:
                affects_joint[p] = True
                p = self.parents[p]
        point_set = set(self.point_nodes)
        dropped_nodes: set[int] = set()
        scaled_any = False
        for ai, animation in enumerate(self.doc.items("animations")):
            extras = self._extras(animation)
            name = str(extras.get("name", animation.get("name", f"animation_{ai}")))
            targets = [(c.get("target", {}).get("node"), c.get("target", {}).get("path"))
                       for c in animation.get("channels", [])]
            trs_nodes = {n for n, p in targets if n is not None and p != "weights"}
            has_weights = any(p == "weights" for _n, p in targets)
            kind = extras.get(CLIP_KIND)
            skeletal = (kind == "skeletal") or (kind is None and any(
                affects_joint[n] for n in trs_nodes if 0 <= n < len(self.nodes)))
            framey = (kind == "frame") or (kind is None and has_weights)
            dropped_nodes |= {n for n in trs_nodes if not affects_joint[n] and n not in point_set}
            fps, count = self._clip_grid(animation, extras)
            times = np.arange(count) / fps
            if kind is not None:
                # Sample exactly at the float32 key times the writer stored.
                times = times.astype(np.float32).astype(np.float64)
            loop = bool(extras.get("effective_loop", extras.get("loop", False)))
            if skeletal and self.joint_nodes:
                clip, scaled = self._skeletal_clip(animation, name, fps, count, times, loop)
                scaled_any |= scaled
                scene.skeletal_clips.append(clip)
            if framey:
                scene.frame_clips.append(self._frame_clip(animation, extras, name, fps, count,
                                                          times, loop, scene, geo))
        moved_meshes = dropped_nodes & set(self._mesh_nodes())
        if dropped_nodes:
            self.report.warn("gltf.node_animation_dropped",
                             f"animation of {len(dropped_nodes)} node(s) that are neither "
                             "joints nor their ancestors dropped"
                             + (" (including mesh nodes: MM3D animates meshes only through "
                                "joints)" if moved_meshes else ""))
        if scaled_any:
            self.report.warn("gltf.animated_scale", "animated scale dropped (MM3D joints "
                             "only rotate and translate)")

    def _mesh_nodes(self) -> list[int]:
        return [i for i, n in enumerate(self.nodes) if "mesh" in n]

    def _clip_grid(self, animation: dict[str, Any], extras: dict[str, Any]) -> tuple[float, int]:
        if "fps" in extras and "frame_count" in extras:
            return float(extras["fps"]), int(extras["frame_count"])
        fps = float(self.options.fps)
        duration = animation_duration(self.doc, animation)
        return fps, int(np.floor(duration * fps + 1e-6)) + 1

    def _skeletal_clip(self, animation: dict[str, Any], name: str, fps: float, count: int,
                       times: np.ndarray, loop: bool) -> tuple[SkeletalClip, bool]:
        trs, _weights, scaled_nodes = animated_trs(self.doc, animation, self.rest, times)
        scaled = any(np.any(np.abs(trs.scale[:, n] - 1.0) > 1e-4) for n in scaled_nodes)
        local = trs_matrices(trs.translation, trs.rotation, trs.scale)
        world = world_matrices(local, self.parents, self.order)
        t, q, _s = anim.decompose_matrix(world[:, self.joint_nodes])
        fj = anim.compose_matrix(t, q)  # (n, J, 4, 4) rigid
        par = self.joint_parent
        fp = np.where(par[None, :, None, None] >= 0, fj[:, np.maximum(par, 0)], np.eye(4))
        posed_local = anim.rigid_inverse(fp) @ fj
        key = anim.rigid_inverse(self.joint_rest_local)[None] @ posed_local
        rot = matrix_to_euler_exact(key[..., :3, :3])
        trans = key[..., :3, 3]
        size = max(1.0, float(np.abs(self.joint_rest_world[:, :3, 3]).max(initial=0.0)))
        moving = (np.abs(rot).max(axis=(0, 2)) > 1e-9) | (np.abs(trans).max(axis=(0, 2))
                                                          > 1e-9 * size)
        frames = np.arange(count, dtype=np.int64)
        keys = {int(j): JointKeys(KeyTrack(frames.copy(), rot[:, j].copy()),
                                  KeyTrack(frames.copy(), trans[:, j].copy()))
                for j in np.flatnonzero(moving)}
        return SkeletalClip(name, fps=fps, frame_count=count, loop=loop, keys=keys), scaled

    def _frame_clip(self, animation: dict[str, Any], extras: dict[str, Any], name: str,
                    fps: float, count: int, times: np.ndarray, loop: bool, scene: Scene,
                    geo: _Geometry) -> FrameClip:
        trs, weights, _scaled = animated_trs(self.doc, animation, self.rest, times)
        positions = np.repeat(scene.positions[None].astype(np.float32), count, axis=0)
        offset = extras.get("target_offset")
        for inst in geo.instances:
            if inst.deltas is None:
                continue
            k_targets = inst.deltas.shape[0]
            if offset is not None:
                w = np.zeros((count, k_targets))
                w[np.arange(count), int(offset) + np.arange(count)] = 1.0
            elif inst.node in weights:
                w = weights[inst.node].reshape(count, -1)[:, :k_targets]
            else:
                continue
            base = scene.positions[inst.vertex_ids]
            posed = base[None] + np.einsum("fk,kvc->fvc", w, inst.deltas)
            positions[:, inst.vertex_ids] = posed.astype(np.float32)
        # Point poses per frame (absolute) from the animation's point channels.
        if self.point_nodes:
            local = trs_matrices(trs.translation, trs.rotation, trs.scale)
            world = world_matrices(local, self.parents, self.order)[:, self.point_nodes]
            p_rot = matrix_to_euler_exact(world[..., :3, :3])
            p_pos = world[..., :3, 3].copy()
        else:
            p_rot = np.zeros((count, 0, 3))
            p_pos = np.zeros((count, 0, 3))
        return FrameClip(name, fps=fps, frame_count=count, loop=loop, positions=positions,
                         point_rotations=p_rot, point_positions=p_pos)

    # -- what is left -----------------------------------------------------------------

    def _report_unsupported(self) -> None:
        for kind in ("cameras",):
            if self.tree.get(kind):
                self.report.info("gltf.dropped", f"{len(self.tree[kind])} {kind} dropped")
        used = [e for e in self.tree.get("extensionsUsed", [])]
        if used:
            self.report.info("gltf.extensions_ignored",
                             "extensions not interpreted: " + ", ".join(sorted(used)))
        meshes = self.doc.items("meshes")
        weighted = [i for i, n in enumerate(self.nodes) if "mesh" in n and self.reachable[i]
                    and any(float(w) != 0 for w in (n.get("weights")
                                                    or meshes[int(n["mesh"])].get("weights")
                                                    or []))]
        if weighted and not self.own:
            self.report.info("gltf.default_weights",
                             "node morph weights of the rest pose ignored (base shape used)")
        if self.doc.items("skins") and len(self.doc.items("skins")) > 1 and self.skin_index is None:
            self.report.warn("gltf.extra_skins", "skins without skinned meshes ignored")
