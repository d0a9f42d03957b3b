"""Builders of hostile inputs for the safety tests and the fuzz seeds: small files that
claim or imply a lot (every one is made here, none is stored)."""

from __future__ import annotations

import base64
import json
import struct
from typing import Any

import numpy as np

from mm3d2x.mm3d.write.writer import encode_mm3d
from mm3d2x.scene import Joint, JointKeys, KeyTrack, Scene, SkeletalClip


def triangle_scene(joint_count: int = 0, *, chain: bool = True) -> Scene:
    """One triangle (three vertices) and ``joint_count`` joints, chained or all roots."""
    scene = Scene(name="hostile")
    scene.positions = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0]], np.float64)
    scene.triangles = np.array([[0, 1, 2]], np.int64)
    scene.joints = [Joint(f"j{i}", (i - 1) if chain else -1, np.zeros(3),
                          np.array([0.01, 0.0, 0.0])) for i in range(joint_count)]
    from mm3d2x.scene import Influences

    scene.vertex_influences = Influences.empty(3)
    if scene.editor is not None and hasattr(scene.editor, "joint_flags"):
        scene.editor.joint_flags = np.zeros(joint_count, np.int64)
    return scene


def frames_times_joints_mm3d(joints: int = 2000, frames: int = 30000) -> bytes:
    """An MM3D file of ``joints`` joints keyed twice each in one clip of ``frames``
    frames: tiny on disk, ``joints × frames`` samples to bake."""
    scene = triangle_scene(joints, chain=False)
    track = KeyTrack(np.array([0, frames - 1], np.int64), np.zeros((2, 3)))
    keys = {j: JointKeys(rotation=track) for j in range(joints)}
    scene.skeletal_clips = [SkeletalClip("long", 30.0, frames, False, keys)]
    return encode_mm3d(scene)


def deep_chain_mm3d(joints: int) -> bytes:
    """An MM3D file whose joints form one chain ``joints`` deep."""
    return encode_mm3d(triangle_scene(joints, chain=True))


def fan_scene(triangles: int) -> Scene:
    """``triangles`` triangles all sharing vertex 0 (valence ``triangles``)."""
    scene = Scene(name="fan")
    angles = np.linspace(0, 2 * np.pi, triangles + 1)
    rim = np.stack([np.cos(angles), np.sin(angles), 0.1 * np.sin(7 * angles)], axis=1)
    scene.positions = np.vstack([[0.0, 0.0, 1.0], rim])
    first = np.arange(1, triangles + 1)
    scene.triangles = np.stack([np.zeros(triangles, np.int64), first, first + 1], axis=1)
    from mm3d2x.scene import Influences

    scene.vertex_influences = Influences.empty(len(scene.positions))
    return scene


def _data_uri(data: bytes) -> str:
    return "data:application/octet-stream;base64," + base64.b64encode(data).decode()


def minimal_gltf(**change: Any) -> dict[str, Any]:
    """A valid one-triangle glTF (buffer as a data URI); ``change`` replaces top-level
    entries (``nodes=…``) after it is built."""
    positions = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0]], np.float32).tobytes()
    indices = np.array([0, 1, 2], np.uint16).tobytes() + b"\0\0"
    data = positions + indices
    tree: dict[str, Any] = {
        "asset": {"version": "2.0"},
        "scene": 0,
        "scenes": [{"nodes": [0]}],
        "nodes": [{"mesh": 0}],
        "meshes": [{"primitives": [{"attributes": {"POSITION": 0}, "indices": 1}]}],
        "buffers": [{"byteLength": len(data), "uri": _data_uri(data)}],
        "bufferViews": [{"buffer": 0, "byteOffset": 0, "byteLength": 36},
                        {"buffer": 0, "byteOffset": 36, "byteLength": 6}],
        "accessors": [
            {"bufferView": 0, "componentType": 5126, "count": 3, "type": "VEC3",
             "min": [0, 0, 0], "max": [1, 1, 0]},
            {"bufferView": 1, "componentType": 5123, "count": 3, "type": "SCALAR"},
        ],
    }
    tree.update(change)
    return tree


def with_animation(tree: dict[str, Any], end_time: float) -> dict[str, Any]:
    """``tree`` with a translation animation of node 0 whose last key is at ``end_time``."""
    times = np.array([0.0, end_time], np.float32).tobytes()
    values = np.zeros((2, 3), np.float32).tobytes()
    data = times + values
    tree = json.loads(json.dumps(tree))
    tree["buffers"].append({"byteLength": len(data), "uri": _data_uri(data)})
    b = len(tree["buffers"]) - 1
    tree["bufferViews"] += [{"buffer": b, "byteOffset": 0, "byteLength": 8},
                            {"buffer": b, "byteOffset": 8, "byteLength": 24}]
    v = len(tree["bufferViews"])
    tree["accessors"] += [
        {"bufferView": v - 2, "componentType": 5126, "count": 2, "type": "SCALAR",
         "min": [0.0], "max": [end_time]},
        {"bufferView": v - 1, "componentType": 5126, "count": 2, "type": "VEC3"}]
    a = len(tree["accessors"])
    tree["animations"] = [{"samplers": [{"input": a - 2, "output": a - 1}],
                           "channels": [{"sampler": 0, "target": {"node": 0, "path": "translation"}}]}]
    return tree


def glb(tree: dict[str, Any], bin_chunk: bytes = b"") -> bytes:
    """``tree`` (and an optional BIN chunk) as GLB bytes."""
    text = json.dumps(tree).encode()
    text += b" " * (-len(text) % 4)
    chunks = struct.pack("<II", len(text), 0x4E4F534A) + text
    if bin_chunk:
        bin_chunk += b"\0" * (-len(bin_chunk) % 4)
        chunks += struct.pack("<II", len(bin_chunk), 0x004E4942) + bin_chunk
    return struct.pack("<III", 0x46546C67, 2, 12 + len(chunks)) + chunks
