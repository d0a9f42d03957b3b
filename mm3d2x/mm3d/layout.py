"""MM3D byte layout: magic, section codes and the numpy record types of fixed-size
sections. Shared by the reader and the writer; nothing outside ``mm3d2x.mm3d`` uses it.
"""

from __future__ import annotations

import numpy as np

MAGIC = b"MISFIT3D"
MAGIC_2020 = b"MM3D2020"
HEADER_SIZE = 12
TABLE_ENTRY_SIZE = 6
WRITE_VERSION = (1, 7)

UNIFORM_BIT = 0x8000  # Type B: one element size in the section header
DIRTY_BIT = 0x4000  # copied through by a program that did not understand it
CODE_MASK = 0x3FFF

# Section codes (``type & CODE_MASK``).
META = 0x1001
UNKNOWN_TYPE_INFO = 0x1002
GROUPS = 0x0101
EMBEDDED_TEXTURES = 0x0141
EXTERNAL_TEXTURES = 0x0142
MATERIALS = 0x0161
PROJECTION_TRIANGLES = 0x016C
CANVAS_BACKGROUNDS = 0x0191
SKELETAL_ANIMS = 0x0301
FRAME_ANIMS = 0x0321
FRAME_ANIM_POINTS = 0x0326
FRAME_RELATIVE_ANIMS = 0x0341
VERTICES = 0x0001
TRIANGLES = 0x0021
TRIANGLE_NORMALS = 0x0026
JOINTS = 0x0041
JOINT_VERTICES = 0x0046
POINTS = 0x0061
SMOOTHNESS_ANGLES = 0x0106
WEIGHTED_INFLUENCES = 0x0146
TEXTURE_PROJECTIONS = 0x0168
TEXTURE_COORDINATES = 0x0121
END_OF_FILE = 0x3FFF
# Sections of MM3D2020 only (read only from files of that magic).
TRIANGLE_COLORS = 0x0029
SCALE_FACTORS = 0x0180
OBJECT_COLORS = 0x0181
ANIMATIONS = 0x0342
UTILITIES = 0x0352
UV_ANIMATIONS = 0x0354

SECTION_NAMES: dict[int, str] = {
    META: "meta",
    UNKNOWN_TYPE_INFO: "type info",
    GROUPS: "groups",
    EMBEDDED_TEXTURES: "embedded textures",
    EXTERNAL_TEXTURES: "external textures",
    MATERIALS: "materials",
    PROJECTION_TRIANGLES: "projection triangles",
    CANVAS_BACKGROUNDS: "canvas backgrounds",
    SKELETAL_ANIMS: "skeletal animations",
    FRAME_ANIMS: "frame animations",
    FRAME_ANIM_POINTS: "frame animation points",
    FRAME_RELATIVE_ANIMS: "frame-relative animations",
    VERTICES: "vertices",
    TRIANGLES: "triangles",
    TRIANGLE_NORMALS: "triangle normals",
    JOINTS: "joints",
    JOINT_VERTICES: "joint vertices",
    POINTS: "points",
    SMOOTHNESS_ANGLES: "smoothness angles",
    WEIGHTED_INFLUENCES: "weighted influences",
    TEXTURE_PROJECTIONS: "texture projections",
    TEXTURE_COORDINATES: "texture coordinates",
    END_OF_FILE: "end of file",
}

#: Names of the MM3D2020-only sections (unknown, so kept raw, in MISFIT3D files).
SECTION_NAMES_2020: dict[int, str] = {
    TRIANGLE_COLORS: "triangle colors",
    SCALE_FACTORS: "scale factors",
    OBJECT_COLORS: "object colors",
    ANIMATIONS: "animations",
    UTILITIES: "utilities",
    UV_ANIMATIONS: "uv animations",
}

#: Codes the reference program knows but never reads: neither decoded nor preserved.
KNOWN_UNREAD = frozenset(
    {TRIANGLE_NORMALS, UNKNOWN_TYPE_INFO, EMBEDDED_TEXTURES, FRAME_RELATIVE_ANIMS}
)


# Little-endian packed record types of the fixed-size elements.
VERTEX_DTYPE = np.dtype([("flags", "<u2"), ("xyz", "<f4", (3,))])
TRIANGLE_DTYPE = np.dtype([("flags", "<u2"), ("v", "<u4", (3,))])
TRIANGLE_NORMAL_DTYPE = np.dtype(
    [("flags", "<u2"), ("triangle", "<u4"), ("normals", "<f4", (3, 3))]
)
TEXCOORD_DTYPE = np.dtype(
    [("flags", "<u2"), ("triangle", "<u4"), ("s", "<f4", (3,)), ("t", "<f4", (3,))]
)
JOINT_DTYPE = np.dtype(
    [
        ("flags", "<u2"),
        ("name", "S40"),
        ("parent", "<i4"),
        ("rotation", "<f4", (3,)),
        ("translation", "<f4", (3,)),
    ]
)
JOINT_VERTEX_DTYPE = np.dtype([("vertex", "<u4"), ("joint", "<i4")])
POINT_DTYPE = np.dtype(
    [
        ("flags", "<u2"),
        ("name", "S40"),
        ("type", "<i4"),
        ("joint", "<i4"),
        ("rotation", "<f4", (3,)),
        ("position", "<f4", (3,)),
    ]
)
SMOOTH_ANGLE_DTYPE = np.dtype([("group", "<u4"), ("angle", "u1")])
INFLUENCE_DTYPE = np.dtype(
    [
        ("object", "u1"),
        ("index", "<u4"),
        ("joint", "<u4"),
        ("kind", "u1"),
        ("weight", "i1"),
    ]
)
PROJECTION_DTYPE = np.dtype(
    [
        ("flags", "<u2"),
        ("name", "V40"),
        ("type", "<i4"),
        ("position", "<f4", (3,)),
        ("up", "<f4", (3,)),
        ("seam", "<f4", (3,)),
        ("range", "<f4", (4,)),
    ]
)
KEYFRAME_DTYPE = np.dtype(
    [("joint", "<u4"), ("kind", "u1"), ("value", "<f4", (3,))]
)
#: MM3D2020 2.0 joints and points: the 1.x record, then the rest scale.
JOINT_2020_DTYPE = np.dtype(
    [
        ("flags", "<u2"),
        ("name", "S40"),
        ("parent", "<i4"),
        ("rotation", "<f4", (3,)),
        ("translation", "<f4", (3,)),
        ("scale", "<f4", (3,)),
    ]
)
POINT_2020_DTYPE = np.dtype(
    [
        ("flags", "<u2"),
        ("name", "S40"),
        ("type", "<i4"),
        ("joint", "<i4"),
        ("rotation", "<f4", (3,)),
        ("position", "<f4", (3,)),
        ("scale", "<f4", (3,)),
    ]
)
SCALE_FACTOR_DTYPE = np.dtype([("object", "<u2"), ("index", "<u2"), ("scale", "<f4", (3,))])
OBJECT_COLOR_DTYPE = np.dtype([("object", "<u2"), ("index", "<u2"), ("rgba", "<f4", (4,))])
TRIANGLE_COLOR_DTYPE = np.dtype([("triangle", "<u4"), ("rgba", "<f4", (3, 4))])
#: MM3D2020 2.1 object keyframe: [mode, 0, kind, words], object, frame, 3 floats.
KEY_2021_DTYPE = np.dtype(
    [
        ("mode", "u1"),
        ("zero", "u1"),
        ("kind", "u1"),
        ("words", "u1"),
        ("object", "<u2"),
        ("frame", "<u2"),
        ("value", "<f4", (3,)),
    ]
)
FRAME_POINT_DTYPE = np.dtype([("rotation", "<f4", (3,)), ("position", "<f4", (3,))])

# Influence object types as stored.
OBJECT_VERTEX = 0
OBJECT_POINT = 2

# Material flags.
MATERIAL_TYPE_MASK = 0x0F
CLAMP_S_BIT = 0x10
CLAMP_T_BIT = 0x20

# Skeletal / frame animation flags.
ANIM_LOOP_BIT = 0x01

# Sizes of the fixed elements (checked against the dtypes above).
ELEMENT_SIZES = {
    VERTICES: 14,
    TRIANGLES: 14,
    TRIANGLE_NORMALS: 42,
    TEXTURE_COORDINATES: 30,
    JOINTS: 70,
    JOINT_VERTICES: 8,
    POINTS: 74,
    SMOOTHNESS_ANGLES: 5,
    WEIGHTED_INFLUENCES: 11,
    TEXTURE_PROJECTIONS: 98,
}
assert VERTEX_DTYPE.itemsize == 14 and TRIANGLE_DTYPE.itemsize == 14
assert TRIANGLE_NORMAL_DTYPE.itemsize == 42 and TEXCOORD_DTYPE.itemsize == 30
assert JOINT_DTYPE.itemsize == 70 and POINT_DTYPE.itemsize == 74
assert INFLUENCE_DTYPE.itemsize == 11 and PROJECTION_DTYPE.itemsize == 98
assert KEYFRAME_DTYPE.itemsize == 17 and SMOOTH_ANGLE_DTYPE.itemsize == 5
assert JOINT_2020_DTYPE.itemsize == 82 and POINT_2020_DTYPE.itemsize == 86
assert SCALE_FACTOR_DTYPE.itemsize == 16 and OBJECT_COLOR_DTYPE.itemsize == 20
assert TRIANGLE_COLOR_DTYPE.itemsize == 52 and KEY_2021_DTYPE.itemsize == 20

# MM3D2020 object types (keys, scale factors, object colours) and key kinds.
OBJECT_JOINT = 1
OBJECT_POINT_2020 = 2
KIND_2021_TRANSLATE = 1
KIND_2021_ROTATE = 2
KIND_2021_SCALE = 4
# MM3D2020 2.1 animation flags: type in bits 0-2, wrap in bit 3.
ANIM_TYPE_MASK = 0x07
ANIM_TYPE_SKELETAL = 1
ANIM_TYPE_FRAME = 2
ANIM_TYPE_COMPLEX = 3
ANIM_WRAP_BIT = 0x08
ANIM_HAS_VERTICES = 0x01
ANIM_HAS_JOINTS = 0x02
ANIM_HAS_POINTS = 0x04
# Interpolation modes as stored.
MODE_NONE = 0
MODE_COPY = 1
MODE_STEP = 2
MODE_LINEAR = 3
# Materials: additive blending (MM3D2020 2.1).
MATERIAL_ADDITIVE_BIT = 0x0100


def section_name(code: int) -> str:
    """Human name of a section code (``0x2001`` style for unknown ones)."""
    code &= CODE_MASK
    return SECTION_NAMES.get(code) or SECTION_NAMES_2020.get(code) or f"0x{code:04X}"
