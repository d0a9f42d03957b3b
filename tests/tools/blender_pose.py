"""Pose a glTF file in Blender and save the world positions of every mesh vertex.

Usage (Blender's bundled glTF importer needs a numpy older than 1.24 on PYTHONPATH):

    blender -b --factory-startup --python blender_pose.py -- IN.glb OUT.npz SPEC.json

SPEC.json: ``{"poses": [{"animation": INDEX, "time": SECONDS}, ...]}`` with INDEX the
glTF animation's index. OUT.npz holds ``rest`` (V, 3) — no action assigned — and
``poses`` (P, V, 3) in the order of the spec, all in Blender's world space (Z up), the
meshes' vertices concatenated in object-name order; ``mesh_names`` and ``scene_fps``
say how they were made.

The importer turns each glTF animation into one action per animated object, named
``<animation>_<object>`` (bones animate their armature; morph weights get an action of
the same name on the mesh's shape-key block), and stashes each on a muted NLA track
named after the animation (made unique with ``.001`` suffixes). Tracks, not action
names, say which actions belong to which animation. Coordinates stay in Blender's
space; the caller maps them back to glTF's (and checks the mapping on the rest pose).
Each pose assigns exactly that animation's actions, clears every other, and restores
the properties the importer set (the rest values) first, since evaluating an action
leaves the values of the channels it keyed in place for the next one.

The importer ends by assigning the first animation's actions, and the next depsgraph
update writes that animation's pose at the current frame into the bones and shape
keys: the rest values would be lost before they could be saved. That one convenience
step is switched off here (the animations are still all imported and stashed).
"""

from __future__ import annotations

import json
import struct
import sys

import bpy
import numpy as np


def _arguments() -> tuple[str, str, str]:
    argv = sys.argv[sys.argv.index("--") + 1:] if "--" in sys.argv else []
    if len(argv) != 3:
        raise SystemExit("usage: blender -b --python blender_pose.py -- IN.glb OUT.npz SPEC.json")
    return argv[0], argv[1], argv[2]


def _glb_animation_names(path: str) -> list[str]:
    """Names of the file's animations, as the importer reads them."""
    with open(path, "rb") as fh:
        data = fh.read()
    if data[:4] == b"glTF":
        length = struct.unpack_from("<I", data, 12)[0]
        doc = json.loads(data[20:20 + length])
    else:
        doc = json.loads(data)
    return [a.get("name") or f"Anim_{i}" for i, a in enumerate(doc.get("animations", []))]


def _track_names(names: list[str]) -> list[str]:
    """The importer's NLA track name of each animation (pairwise unique, ≤ 63 bytes)."""
    used: set[str] = set()
    out = []
    for desired in names:
        stem, suffix, counter = desired[:63], "", 1
        while True:
            name = stem + suffix
            if len(name.encode("utf-8")) > 63:
                stem = stem[:-1]
                continue
            if name not in used:
                break
            suffix = f".{counter:03d}"
            counter += 1
        used.add(name)
        out.append(name)
    return out


def _animated_owners() -> list[bpy.types.ID]:
    """Every object and shape-key block that can carry an action."""
    owners: list[bpy.types.ID] = list(bpy.data.objects)
    owners += [key for key in bpy.data.shape_keys]
    return owners


def _assign(track: str | None) -> None:
    """Give each owner the action stashed on its track ``track`` (or none at all)."""
    for owner in _animated_owners():
        ad = owner.animation_data
        if ad is None:
            continue
        ad.action = None
        for nla in ad.nla_tracks:
            nla.mute = True
            if track is not None and nla.name == track and nla.strips:
                ad.action = nla.strips[0].action


def _snapshot() -> list[tuple[object, str, object]]:
    """The importer's values of every property an action may key."""
    saved: list[tuple[object, str, object]] = []
    for obj in bpy.data.objects:
        targets = [obj] + (list(obj.pose.bones) if obj.pose else [])
        for target in targets:
            for prop in ("location", "rotation_quaternion", "rotation_euler", "scale"):
                saved.append((target, prop, tuple(getattr(target, prop))))
    for key in bpy.data.shape_keys:
        for block in key.key_blocks:
            saved.append((block, "value", block.value))
    return saved


def _restore(saved: list[tuple[object, str, object]]) -> None:
    for target, prop, value in saved:
        setattr(target, prop, value)


def _world_vertices(meshes: list[bpy.types.Object]) -> np.ndarray:
    """World positions of the evaluated (deformed) vertices of every mesh object."""
    depsgraph = bpy.context.evaluated_depsgraph_get()
    parts = []
    for obj in meshes:
        evaluated = obj.evaluated_get(depsgraph)
        mesh = evaluated.to_mesh()
        co = np.empty(len(mesh.vertices) * 3, dtype=np.float64)
        mesh.vertices.foreach_get("co", co)
        evaluated.to_mesh_clear()
        world = np.array(evaluated.matrix_world, dtype=np.float64)
        co = co.reshape(-1, 3)
        parts.append(co @ world[:3, :3].T + world[:3, 3])
    return np.concatenate(parts) if parts else np.zeros((0, 3))


def _set_time(seconds: float, fps: float) -> None:
    frame = seconds * fps
    whole = int(np.floor(frame))
    bpy.context.scene.frame_set(whole, subframe=float(frame - whole))


def _keep_rest_values() -> None:
    """Stop the importer from assigning (and so evaluating) its first animation."""
    from io_scene_gltf2.blender.imp import gltf2_blender_animation as imported

    imported.BlenderAnimation.restore_animation = staticmethod(lambda gltf, name: None)


def main() -> None:
    src, out, spec_path = _arguments()
    with open(spec_path, encoding="utf-8") as fh:
        spec = json.load(fh)
    bpy.ops.wm.read_factory_settings(use_empty=True)
    _keep_rest_values()
    bpy.ops.import_scene.gltf(filepath=src)
    scene = bpy.context.scene
    fps = scene.render.fps / scene.render.fps_base  # the importer keyed frames at t·fps
    tracks = _track_names(_glb_animation_names(src))
    meshes = sorted((o for o in bpy.data.objects if o.type == "MESH"), key=lambda o: o.name)

    _assign(None)
    saved = _snapshot()
    _set_time(0.0, fps)
    _restore(saved)
    rest = _world_vertices(meshes)

    poses = []
    for request in spec["poses"]:
        index = int(request["animation"])
        if not 0 <= index < len(tracks):
            raise SystemExit(f"no animation {index} in {src}")
        _assign(tracks[index])
        _restore(saved)
        _set_time(float(request["time"]), fps)
        poses.append(_world_vertices(meshes))

    np.savez(out, rest=rest,
             poses=np.array(poses).reshape(len(poses), rest.shape[0], 3),
             mesh_names=np.array([o.name for o in meshes]),
             scene_fps=np.float64(fps))


main()
