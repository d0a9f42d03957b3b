"""Scene → glTF 2.0 document (.glb with everything embedded, or .gltf + .bin + images)."""

from __future__ import annotations

import errno
import io
import json
import os
import struct
import urllib.parse
from collections.abc import Iterator, Sequence
from itertools import chain
from pathlib import Path
from typing import Any, BinaryIO

import numpy as np

from ... import anim, outputs
from ...anim.rotations import rigid_inverse
from ...atomic import staged_output
from ...naming import gltf_safe_name, unique_clip_names, unique_names
from ...options import WriteOptions
from ...report import OutputError, Report
from ...scene import FrameClip, Scene, SkeletalClip
from ...skin import usable_weights
from .animation import AnimationWriter, MorphPlan
from .buffer import GltfBuilder
from .dropped import report_dropped
from .materials import MaterialWriter
from .mesh import corner_normals, weld_mesh
from .primitives import group_extras, mesh_json
from .skin import (
    ROLE,
    NodeLayout,
    add_skeleton_nodes,
    inverse_bind_matrices,
    needs_rest_root,
    point_attachment,
    point_influence_extras,
    point_influenced,
    trs_json_rows,
)
from .vertex_storage import vertex_storage

#: Name of the synthetic never-animated root joint.
REST_ROOT_NAME = "mm3d_rest_root"
#: More morph targets than this are not supported by many real-time viewers.
MORPH_TARGET_COMFORT = 64


class Document:
    """A finished document: JSON tree, binary buffer, image files (``.gltf`` only)."""

    def __init__(self, tree: dict[str, Any], chunks: Sequence[bytes | memoryview], length: int,
                 files: dict[str, bytes]) -> None:
        self.tree = tree
        self.chunks = chunks
        self.length = length
        self.files = files

    def write_glb(self, out: BinaryIO) -> None:
        """The GLB container: JSON chunk (space padded) then BIN chunk (zero padded)."""
        # The tree is plain dicts and lists built here, never cyclic: no cycle check.
        text = json.dumps(self.tree, separators=(",", ":"), ensure_ascii=False,
                          allow_nan=False, check_circular=False).encode("utf-8")
        text += b" " * ((-len(text)) % 4)
        total = 12 + 8 + len(text) + (8 + self.length if self.length else 0)
        pieces: list[bytes | memoryview] = [struct.pack("<IIIII", 0x46546C67, 2, total, len(text), 0x4E4F534A), text]
        if self.length:
            pieces.append(struct.pack("<II", self.length, 0x004E4942))
            pieces.extend(self.chunks)
        write_pieces(out, pieces)

    def write_bin(self, out: BinaryIO) -> None:
        """The binary buffer, piece by piece."""
        write_pieces(out, self.chunks)


#: Pieces handed to one writev call (POSIX guarantees at least 16, Linux takes 1024).
_IOV_BATCH = 512


def write_pieces(out: BinaryIO, pieces: Sequence[bytes | memoryview]) -> None:
    """Write ``pieces`` in order: gathered into few system calls when ``out`` is an
    unbuffered file (a model's buffer is tens of separate pieces), else one by one."""
    writev = getattr(os, "writev", None)
    if writev is None or not isinstance(out, io.FileIO):
        for piece in pieces:
            out.write(piece)
        return
    fd = out.fileno()
    views = [memoryview(p) for p in pieces if len(p)]
    while views:
        batch = views[:_IOV_BATCH]
        written = writev(fd, batch)
        if written <= 0:
            raise OSError(errno.EIO, "nothing written")
        done = 0
        # A short write: drop what went out, resume inside the piece it stopped in.
        while done < len(batch) and written >= len(batch[done]):
            written -= len(batch[done])
            done += 1
        del views[:done]
        if written:
            views[0] = views[0][written:]


def build_document(scene: Scene, options: WriteOptions, report: Report, *, embed: bool,
                   bin_name: str | None = None, texture_folder: str = "") -> Document:
    """Translate a scene into a glTF document (see the module docs of the backend)."""
    b = GltfBuilder()
    welded = weld_mesh(scene, corner_normals(scene, options.normals), report)

    need_default = any(p.material is None for p in welded.primitives)
    mats = MaterialWriter(b, scene, embed=embed, report=report, texture_folder=texture_folder)
    material_index, default_index = mats.write_all(need_default)

    # Skeleton: skin only when some exported vertex is weighted.
    parents = anim.joint_parents(scene, report) if scene.joints else np.zeros(0, np.int64)
    weights = usable_weights(scene)
    used_weights = weights.weights[welded.source_vertex]
    skinned = bool(np.any(used_weights > 0)) and bool(welded.primitives)
    if scene.joints and not skinned and welded.primitives:
        report.info("mesh-unskinned", "no vertex is weighted to a joint; mesh written unskinned")
    with_rest = skinned and needs_rest_root(scene, parents, welded.source_vertex, weights)

    names = unique_names([scene.name] + [j.name for j in scene.joints] + [REST_ROOT_NAME]
                         + [p.name for p in scene.points],
                         lambda s: gltf_safe_name(s, "node"))
    joint_names = names[1:1 + len(scene.joints) + 1]
    point_names = names[2 + len(scene.joints):]

    nodes = b.json["nodes"]
    root_nodes: list[int] = []
    mesh_node = None
    if welded.primitives:
        mesh_node = len(nodes)
        nodes.append({"name": names[0]})
        root_nodes.append(mesh_node)
    layout = NodeLayout()
    if scene.joints:
        layout = add_skeleton_nodes(nodes, scene, joint_names, parents, with_rest, report)
        root_nodes += layout.root_nodes
    root_nodes += _add_points(nodes, scene, layout, point_names)

    selected = list(scene.clips())
    plans = _morph_plans(scene, selected, options, report)
    target_count = sum(p.count for p in plans)
    if target_count > MORPH_TARGET_COMFORT:
        report.warn("morph-targets-many",
                    f"{target_count} morph targets (one per frame); many viewers handle "
                    f"at most {MORPH_TARGET_COMFORT}: choose clips with --clips SEL,..., "
                    "write one file per clip with --split-clips, or leave frame clips out "
                    "with --vertex-anim none")

    storage = vertex_storage(options.quantize, options.compress,
                             lambda: chain([welded.positions],
                                           _frame_positions(plans, welded)))
    if mesh_node is not None:
        mesh = mesh_json(b, scene, welded, material_index, default_index, plans, options,
                         skin_slots=layout if skinned else None, storage=storage,
                         skin=weights)
        nodes[mesh_node].update(storage.node_transform(skinned))
        nodes[mesh_node]["mesh"] = b.add("meshes", mesh)
        nodes[mesh_node]["extras"] = {ROLE: "mesh", "name": scene.name,
                                      "groups": group_extras(scene)}
        if skinned:
            skin = {"joints": layout.joint_nodes + ([layout.rest_root]
                                                    if layout.rest_root is not None else []),
                    "inverseBindMatrices": b.add_accessor(
                        storage.bind_matrices(inverse_bind_matrices(layout)), type_="MAT4"),
                    "name": names[0]}
            if len(layout.root_nodes) == 1:
                skin["skeleton"] = layout.root_nodes[0]
            nodes[mesh_node]["skin"] = b.add("skins", skin)

    writer = AnimationWriter(b, scene, layout, options, report)
    writer.names = unique_clip_names(selected)
    animated_points = np.flatnonzero(point_influenced(scene) & (layout.point_parent_joint < 0))
    plan_of = {p.clip_id: p for p in plans}
    for cid, clip in selected:
        if isinstance(clip, SkeletalClip):
            writer.skeletal(cid, clip, animated_points if scene.joints else np.zeros(0, int),
                            plan_of.get(cid), mesh_node, target_count)
        elif cid in plan_of:
            writer.frame(plan_of[cid], mesh_node, target_count)

    report_dropped(scene, report)
    tree = _assemble(b, scene, root_nodes)
    if storage.extensions_used and mesh_node is not None:
        tree["extensionsUsed"] = list(storage.extensions_used)
        tree["extensionsRequired"] = list(storage.extensions_required)
    if b.length:
        buffer: dict[str, Any] = {"byteLength": b.length}
        if not embed:
            buffer["uri"] = urllib.parse.quote(bin_name or "buffer.bin")
        tree["buffers"] = [buffer]
    if options.compress == "meshopt" and b.length:
        from ..meshopt import compress_document

        chunks, length = compress_document(tree, b"".join(b.chunks()))
        return Document(tree, chunks, length, mats.files.files)
    return Document(tree, b.chunks(), b.length, mats.files.files)


def _frame_positions(plans: list[MorphPlan], welded: Any) -> Iterator[np.ndarray]:
    """Every exported frame's positions of the glTF vertices, one at a time."""
    for p in plans:
        for f in range(p.count):
            yield np.asarray(p.clip.positions[f], np.float64)[welded.source_vertex]


def _add_points(nodes: list[dict[str, Any]], scene: Scene, layout: NodeLayout,
                names: list[str]) -> list[int]:
    """Point nodes: children of their joint when attached to exactly one, else roots."""
    if not scene.points:
        layout.point_parent_joint = np.zeros(0, np.int64)
        return []
    attach = point_attachment(scene) if scene.joints else np.full(len(scene.points), -1)
    layout.point_parent_joint = attach
    world = anim.rest_point_matrices(scene)
    local = world.copy()
    on_joint = np.flatnonzero(attach >= 0)
    if on_joint.size:
        local[on_joint] = rigid_inverse(layout.rest_world[attach[on_joint]]) @ world[on_joint]
    t, q, _s = anim.decompose_matrix(local)
    roots = []
    trs = trs_json_rows(t, q)
    for i, point in enumerate(scene.points):
        node: dict[str, Any] = {"name": names[i]}
        node.update(trs[i])
        node["extras"] = {ROLE: "point", "name": point.name, "index": i,
                          "influences": point_influence_extras(scene, i)}
        index = len(nodes)
        nodes.append(node)
        layout.point_nodes.append(index)
        if attach[i] >= 0:
            nodes[layout.joint_nodes[attach[i]]].setdefault("children", []).append(index)
        else:
            roots.append(index)
    return roots


def _morph_plans(scene: Scene, selected: list[tuple[str, Any]], options: WriteOptions,
                 report: Report) -> list[MorphPlan]:
    plans: list[MorphPlan] = []
    offset = 0
    for cid, clip in selected:
        if isinstance(clip, SkeletalClip) and clip.morph is not None:
            clip = clip.morph  # its vertex frames: morph targets of the same animation
        if not isinstance(clip, FrameClip):
            continue
        if options.vertex_anim == "none":
            report.info("frame-clip-skipped",
                        f"frame clip {clip.name!r} not written (vertex_anim=none)")
            continue
        frames = min(int(clip.frame_count), int(clip.positions.shape[0]))
        if frames <= 0:
            report.info("clip-empty", f"frame clip {clip.name!r} has no frames; not written")
            continue
        plans.append(MorphPlan(cid, clip, offset, frames))
        offset += frames
    return plans


def _assemble(b: GltfBuilder, scene: Scene, root_nodes: list[int]) -> dict[str, Any]:
    from ... import __version__

    asset_extras: dict[str, Any] = {
        "mm3d_metadata": [[k, v] for k, v in scene.metadata],
        "source_format": scene.source.format,
        "source_version": scene.source.version,
        "converter": f"mm3d2x {__version__}",
        "model_name": scene.name,
    }
    tree: dict[str, Any] = {
        "asset": {"version": "2.0", "generator": f"mm3d2x {__version__}",
                  "extras": asset_extras},
        "scene": 0,
        "scenes": [{"name": gltf_safe_name(scene.name, "scene")}],
    }
    if root_nodes:
        tree["scenes"][0]["nodes"] = root_nodes
    for kind, items in b.json.items():
        if items:
            tree[kind] = items
    return tree


def write_scene(scene: Scene, path: Path, *, options: WriteOptions, report: Report) -> None:
    """Write ``path`` (.glb, or .gltf with its .bin and images beside it) atomically."""
    path = Path(path)
    embed = path.suffix.lower() == ".glb"
    bin_name = outputs.bin_name(path)
    doc = build_document(scene, options, report, embed=embed, bin_name=bin_name,
                         texture_folder=outputs.texture_folder_name(path))
    try:
        # A .glb is one file: staged beside itself, without a staging folder.
        with staged_output(path, replaces=outputs.side_file_names(path),
                           main_beside=embed) as stage:
            if embed:
                with open(stage.file(path.name), "wb", buffering=0) as out:
                    doc.write_glb(out)
                return
            text = json.dumps(doc.tree, indent=2, ensure_ascii=False, allow_nan=False,
                              check_circular=False)
            stage.write_bytes(path.name, (text + "\n").encode("utf-8"))
            if doc.length:
                with open(stage.file(bin_name), "wb", buffering=0) as out:
                    doc.write_bin(out)
            for name, data in doc.files.items():
                stage.write_bytes(name, data)
    except OSError as exc:
        raise OutputError(f"cannot write output: {exc.strerror or exc}",
                          file=str(path)) from exc
