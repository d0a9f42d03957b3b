"""The registry of report codes: every code a :class:`~mm3d2x.report.Report` entry can
carry, declared once with its severity and a one-line meaning.

Spelling: lower-case kebab words naming what happened (``texture-missing``), with no
format prefix: the same event has the same code whichever format is read or written,
and the entry's ``file`` and ``section`` say where. Emit a code by its string through
``report.warn`` / ``report.info`` / ``report.error`` with the severity declared here;
the test suite fails on an emitted code that is not declared here, or one emitted
with another severity. docs/report-codes.md is generated from this table
(``python -m mm3d2x.codes``).
"""

from __future__ import annotations

import re
import sys
from dataclasses import dataclass

from .report import Severity

SPELLING = re.compile(r"[a-z0-9]+(?:-[a-z0-9]+)*")


@dataclass(frozen=True)
class ReportCode:
    """One declared code. ``replaces`` lists the earlier spellings it took over."""

    name: str
    severity: Severity
    meaning: str
    area: str
    replaces: tuple[str, ...] = ()


REGISTRY: dict[str, ReportCode] = {}


def _declare(area: str, *codes: tuple[str, Severity, str] | tuple[str, Severity, str, tuple[str, ...]]
             ) -> None:
    """Declare the ``(name, severity, meaning[, replaces])`` codes of one area."""
    for name, severity, meaning, *rest in codes:
        if not SPELLING.fullmatch(name):
            raise ValueError(f"report code {name!r} is not lower-case kebab")
        if name in REGISTRY:
            raise ValueError(f"report code {name!r} declared twice")
        if not meaning or "\n" in meaning:
            raise ValueError(f"report code {name!r} needs a one-line meaning")
        REGISTRY[name] = ReportCode(name, severity, meaning, area, rest[0] if rest else ())


_declare(
    "reading MM3D",
    ("version-newer", "warning",
     "the file's minor version is newer than 1.7; it is read as 1.7"),
    ("eof-entry-missing", "warning",
     "the MM3D offset table has no end-of-file entry; the file size is not checked"),
    ("section-duplicate", "warning",
     "a section appears twice in the MM3D offset table; the first one wins"),
    ("section-dirty", "warning",
     "a section carries the MM3D 'dirty' flag; it is read as usual"),
    ("section-unknown", "info",
     "an MM3D section of unknown type is kept as raw bytes"),
    ("text-not-utf8", "warning",
     "MM3D text is not UTF-8; it is decoded as Windows-1252"),
    ("element-size-larger", "warning",
     "MM3D elements declare more bytes than their known fields; the rest is skipped"),
    ("frame-size-old-writer", "info",
     "frame elements are 4 bytes per frame too large (writers up to 1.3.6); read sequentially"),
    ("group-duplicate-triangle", "warning",
     "a group lists a triangle more than once; the duplicates are merged"),
    ("triangle-in-several-groups", "warning",
     "triangles belong to more than one group; each group draws them"),
    ("texture-count-overstated", "warning",
     "the texture section counts more textures than it holds (an old writer's bug)"),
    ("texture-index-out-of-range", "warning",
     "a material names a texture that does not exist; it is left untextured"),
    ("material-type-unknown", "warning",
     "a material has an unknown type; it is treated as blank"),
    ("projection-index-out-of-range", "warning",
     "a projection-triangle entry names a projection that does not exist; ignored"),
    ("projection-triangle-missing", "warning",
     "a projection-triangle entry names triangles that do not exist; ignored"),
    ("background-path-cut", "warning",
     "a background image path lost its last character (1.3.13 writer bug); resynchronised"),
    ("background-view-invalid", "warning",
     "a background image is for a view that does not exist; ignored"),
    ("texcoord-triangle-missing", "warning",
     "texture-coordinate records name triangles that do not exist; ignored"),
    ("smooth-angle-group-missing", "warning",
     "smoothing-angle records name groups that do not exist; ignored"),
    ("smooth-angle-clamped", "warning",
     "smoothing angles above 180° are clamped to 180°"),
    ("joint-parent-byteswapped", "warning",
     "joint parents stored big-endian (old Misfit Model 3D) are byte-swapped"),
    ("joint-parent-invalid", "warning",
     "joints stored with a negative parent other than -1 are read as roots"),
    ("joint-parent-self", "warning",
     "a joint is stored as its own parent; kept as stored"),
    ("joint-parent-forward", "warning",
     "a joint's parent comes after it; kept as stored and evaluated topologically"),
    ("point-joint-out-of-range", "warning",
     "points name joints that do not exist; they stay unattached"),
    ("influence-limit", "warning",
     "more joint influences per vertex or point than are kept; the weakest or extra ones are dropped",
     ("gltf.influences_dropped", "usd-influences-truncated")),
    ("influence-object-unknown", "warning",
     "influence records are for an object type other than vertex or point; ignored"),
    ("influence-out-of-range", "warning",
     "influence records name a vertex, point or joint that does not exist; ignored"),
    ("point-influence-sum-nonpositive", "warning",
     "a point's influence weights sum to zero or less (the program moves it to the origin)"),
    ("keyframe-joint-out-of-range", "warning",
     "keyframes name joints that do not exist; dropped"),
    ("frame-animation-no-vertices", "warning",
     "a frame animation has frames but the model has no vertices"),
    ("frame-points-animation-missing", "warning",
     "frame-animation point data names an animation that does not exist; ignored"),
    ("frame-points-frame-count", "warning",
     "frame-animation point data has a different frame count than its animation"),
)

_declare(
    "reading MM3D2020",
    ("element-size-by-version", "info",
     "an MM3D2020 section declares another record size than its version lays out; "
     "the version's size is read (some fork writers declared wrong sizes)"),
    ("element-size-smaller", "warning",
     "an MM3D2020 2.0 element declares fewer bytes than it holds; read sequentially"),
    ("section-ignored", "warning",
     "a section its format version does not use (legacy animations in 2.1) is ignored, "
     "as the program does"),
    ("frame-times-invalid", "warning",
     "an animation's frame times are not finite, ascending and non-negative; made so"),
    ("animation-length-invalid", "warning",
     "an animation's length is shorter than its last frame time; the last time is used"),
    ("animation-type-unknown", "warning",
     "an animation of a type other than skeletal, frame or both is skipped"),
    ("animation-content-ignored", "warning",
     "an animation stores keys its type does not play (the program ignores them too)"),
    ("keyframe-out-of-range", "warning",
     "keys naming objects or frames that do not exist are dropped"),
    ("keyframe-kind-unknown", "warning",
     "keys of a kind other than translate, rotate or scale are dropped"),
    ("scale-factor-object-missing", "warning",
     "scale factors naming joints or points that do not exist are ignored"),
    ("triangle-color-missing", "warning",
     "triangle colours naming triangles that do not exist are ignored"),
    ("utility-group-missing", "warning",
     "a utility names groups that do not exist; they are ignored"),
    ("uv-animation-utility-missing", "warning",
     "a UV animation names no UV-animation utility; it is kept for no group"),
)

_declare(
    "reading any format",
    ("format-mismatch", "warning",
     "the file's content is another format than its extension says; it is read by its content"),
)

_declare(
    "reading glTF and USD",
    ("up-axis-z", "info",
     "the model is Z-up (its file says so, or --up-axis z); it is turned to Y-up, once",
     ("usd-z-up",)),
    ("content-dropped", "info",
     "content MM3D cannot hold (cameras, lights, other prim types) is dropped",
     ("gltf.dropped", "usd-prim-dropped")),
    ("extensions-ignored", "info",
     "glTF extensions used by the file are not interpreted",
     ("gltf.extensions_ignored",)),
    ("skeleton-extra-dropped", "warning",
     "more than one skin or skeleton: MM3D has one, so the others' meshes are read unskinned",
     ("gltf.extra_skins", "usd-skeleton-dropped")),
    ("blend-shapes-dropped", "warning",
     "blend shapes are dropped (MM3D has no morph targets on import)",
     ("usd-blendshapes-dropped",)),
    ("morph-weights-ignored", "info",
     "node morph weights of the rest pose are ignored; the base shape is used",
     ("gltf.default_weights",)),
    ("mesh-unskinned", "info",
     "a mesh has no skin; it stays at its rest pose",
     ("gltf.unskinned", "usd-mesh-unskinned")),
    ("mesh-invalid-dropped", "warning",
     "a mesh's topology is inconsistent; the mesh is dropped",
     ("usd-mesh-invalid",)),
    ("faces-degenerate-dropped", "warning",
     "faces with fewer than 3 corners are dropped",
     ("usd-faces-dropped",)),
    ("polygons-triangulated", "info",
     "polygons are fan-triangulated",
     ("usd-triangulated",)),
    ("primitives-dropped", "warning",
     "point and line primitives are dropped (MM3D holds triangles only)",
     ("gltf.primitives_dropped",)),
    ("attributes-dropped", "info",
     "vertex attributes MM3D cannot hold are dropped",
     ("gltf.attributes_dropped",)),
    ("normals-recomputed", "info",
     "normals in the file are not read; they are recomputed as the program does",
     ("gltf.normals_recomputed", "usd-normals-recomputed")),
    ("texcoords-mismatch-dropped", "warning",
     "texture coordinates do not match the mesh; dropped",
     ("usd-uv-size",)),
    ("texcoord-set-other", "info",
     "a material uses a texture-coordinate set other than the first; the first is read",
     ("gltf.texcoord_set",)),
    ("material-unsupported", "info",
     "a material is not a UsdPreviewSurface; default values are used",
     ("usd-material-unsupported",)),
    ("joint-scale-dropped", "warning",
     "joint transforms carry scale; MM3D joints are rigid, so it is dropped",
     ("gltf.scaled_joint", "usd-joint-scale")),
    ("bind-pose-missing", "info",
     "a skeleton has no bind transforms; the rest pose is used",
     ("usd-no-bind-pose",)),
    ("inverse-bind-mismatch", "warning",
     "inverse bind matrices disagree with the joints' rest transforms; animation may differ slightly",
     ("gltf.ibm_mismatch",)),
    ("skin-bind-space", "info",
     "the skin binds the mesh in a space other than its node's; rest geometry follows the skin",
     ("gltf.bind_space",)),
    ("node-animation-dropped", "warning",
     "animation of nodes that are neither joints nor their ancestors is dropped",
     ("gltf.node_animation_dropped",)),
    ("animated-scale-dropped", "warning",
     "animated scale is dropped (MM3D joints only rotate and translate)",
     ("gltf.animated_scale",)),
    ("point-animation-dropped", "warning",
     "time-sampled points are dropped; the first sample is kept",
     ("usd-point-animation-dropped",)),
    ("animation-resampled", "info",
     "an animation is resampled at the clip's fps",
     ("usd-animation-resampled",)),
)

_declare(
    "textures and materials (reading and writing)",
    ("texture-missing", "warning",
     "a texture's image file is not found; its materials are untextured in the output",
     ("gltf.image_missing", "gltf.texture_missing", "usd-texture-missing")),
    ("texture-unreadable", "warning",
     "a texture's image cannot be decoded; it is written without the image (MM3D keeps the path)",
     ("gltf.image_unreadable", "gltf.texture_unreadable", "usd-texture-unreadable", "mm3d-texture-unwritable")),
    ("material-no-texture", "warning",
     "a material is textured but names no texture",
     ("mm3d-material-no-texture",)),
    ("texture-path-rewritten", "info",
     "a texture path is stored relative to the output folder",
     ("mm3d-texture-path-rewritten",)),
    ("images-written-beside", "info",
     "images the source carried are written into the MM3D output's OUT_textures folder",
     ("mm3d-images-written",)),
)

_declare(
    "untrusted input (SECURITY.md)",
    ("texture-refused", "warning",
     "a texture lies outside the asset root, is no regular file, a URL or over the size cap; "
     "not opened, its materials are untextured"),
    ("influences-invalid", "warning",
     "a USD mesh's joint-influence primvars break the schema's rules; read unskinned"),
    ("library-warning", "warning",
     "a library used for reading or writing (Pillow, numpy, OpenUSD) warned; its message"),
)

_declare(
    "the scene and its animation",
    ("joint-parent-self-rooted", "error",
     "a joint is its own parent; it is evaluated as a root"),
    ("joint-parent-invalid-rooted", "error",
     "a joint's parent index does not exist; it is evaluated as a root"),
    ("joint-parent-cycle", "error",
     "joints form a parent cycle; the lowest-numbered one is evaluated as a root"),
    ("point-multi-influence", "warning",
     "a point follows several joints; its pose is blended per frame"),
    ("point-weights-nonpositive", "warning",
     "a point's influence weights sum to zero or less; it stays at its rest pose"),
    ("clip-fps-invalid", "warning",
     "a clip's fps is not a positive finite number; a fallback is used"),
    ("clip-empty", "info",
     "a clip has no frames or animates nothing; not written, or written as the rest pose",
     ("gltf.empty_clip", "usd-empty-clip", "frame-clip-empty")),
    ("legacy-loop", "info",
     "a pre-1.7 file stores no loop setting; its clips loop, as the program that wrote it played them"),
    ("legacy-loop-off", "info",
     "a pre-1.7 file stores no loop setting; its clips play once, as today's program does"),
    ("legacy-loop-kept-off", "info",
     "a pre-1.7 source written as MM3D 1.7 keeps loop off, as the program's re-save does"),
)

_declare(
    "writing glTF and USD",
    ("option-not-applicable", "warning",
     "an option that cannot affect this input or output (e.g. --quantize for USD) is "
     "ignored; never a failure under --strict"),
    ("editor-data-dropped", "info",
     "editor-only data (projections, backgrounds, metadata...) is not written",
     ("gltf.editor_data_dropped", "usd-editor-data-dropped")),
    ("group-material-missing", "warning",
     "a group names a material that does not exist; it is drawn without material",
     ("gltf.bad_material",)),
    ("group-overlap-written-once", "info",
     "triangles in several groups are written once, in the last group (as drawn)",
     ("gltf.group_overlap",)),
    ("normal-fallback", "info",
     "corner normals of degenerate triangles are undefined; the face normal or +Y is used",
     ("gltf.normal_fallback",)),
    ("non-finite-zeroed", "warning",
     "non-finite numbers (NaN, inf) in the scene are written as 0",
     ("gltf.non_finite",)),
    ("influence-kinds-dropped", "info",
     "influence kinds (automatic / remainder) are not kept; the resolved weights are",
     ("gltf.influence_kinds",)),
    ("influence-weight-negligible", "info",
     "influences with negligible weight are not written (skinning ignores them)",
     ("gltf.influences_ignored",)),
    ("weights-normalised", "info",
     "vertex weights are written normalised (MM3D normalises them when skinning)",
     ("gltf.weights_normalised",)),
    ("keys-baked", "info",
     "skeletal keys are written as per-frame samples",
     ("gltf.keys_baked",)),
    ("sample-times-collapsed", "warning",
     "animation sample times collapse in float32; the duplicates are dropped",
     ("gltf.times_collapsed",)),
    ("morph-targets-many", "warning",
     "a frame animation needs more morph targets than many viewers handle",
     ("gltf.many_targets",)),
    ("frame-clip-skipped", "info",
     "a frame clip is not written (vertex animation is off)",
     ("gltf.frame_clip_skipped",)),
    ("frame-clip-incomplete", "warning",
     "a frame clip does not hold every vertex; not written",
     ("gltf.bad_frame_clip",)),
    ("arkit-variants", "info",
     "Quick Look plays only the selected clip variant",
     ("usd-arkit-variants",)),
)

_declare(
    "writing per-key clips as classic ones",
    ("slerp-as-nlerp", "info",
     "the output blends rotations by normalised lerp and wraps loops across the loop "
     "point; the source's per-key rules agree at its keys, not always between them"),
    ("step-keys-held", "info",
     "step keys are written as a hold key one frame before each (exact at whole frames)"),
    ("frame-times-resampled", "warning",
     "keys or frames at fractional or uneven times are resampled at every whole frame"),
    ("scale-keys-dropped", "warning", "scale keys are dropped: the output has none"),
    ("rest-scale-dropped", "warning",
     "rest scales of joints or points are dropped: the output has none"),
    ("clip-split", "warning",
     "a clip with joint keys and vertex frames becomes a skeletal and a frame clip"),
    ("uv-animation-dropped", "warning", "UV animations are dropped: the output has none"),
    ("corner-colors-dropped", "warning",
     "triangle corner colours are dropped: the output has none"),
    ("additive-blend-dropped", "warning",
     "additive blending of materials is dropped: the output has none"),
    ("uv-animation-shared-material", "info",
     "a UV animation moves a material other groups share; they move with it"),
    ("uv-animation-approximated", "info",
     "a UV animation scales and rotates: the output's 2-D transform composes them "
     "slightly differently from the source's matrix"),
    ("vertex-frames-dropped", "warning",
     "the vertex frames of a clip that also has joint keys are not written in this "
     "output; its joint motion is"),
    ("rest-scale-approximated", "warning",
     "a joint with a non-uniform rest scale turns: node TRS cannot hold rest · key "
     "exactly"),
)

_declare(
    "writing MM3D",
    ("model-flags-dropped", "info",
     "the reserved model flags are written as 0, as the program writes them",
     ("mm3d-model-flags-dropped",)),
    ("text-clipped", "warning",
     "text is clipped to fit its MM3D field",
     ("mm3d-text-clipped",)),
    ("name-clipped", "warning",
     "a name is clipped to the 39 bytes its MM3D field holds",
     ("mm3d-name-clipped",)),
    ("float-overflow", "warning",
     "values exceed the float32 range; written as infinity",
     ("mm3d-float-overflow",)),
    ("texcoords-default", "info",
     "the scene has no texture coordinates; the program's defaults are written",
     ("mm3d-default-uvs",)),
    ("background-replaced", "warning",
     "a background image replaces an earlier one for the same view",
     ("mm3d-background-replaced",)),
    ("frame-data-resized", "warning",
     "frame data is for a different number of objects than the model has; resized",
     ("mm3d-frame-data-resized",)),
)


#: The area of the codes that say why an input failed: the ``code`` of the error object
#: (``--report``, ``info --json``) and of a batch report's ``error``. Each
#: :class:`~mm3d2x.report.MM3DError` class names its own as ``code``.
FAILURE = "why an input failed (the error object's code)"

_declare(
    FAILURE,
    ("bad-magic", "error", "the file does not start with its format's signature"),
    ("unsupported-version", "error", "a format version or variant this reader cannot decode"),
    ("truncated", "error", "data runs past the end of the file or of its section"),
    ("corrupt-data", "error", "values that cannot be interpreted (offsets, indices, sizes)"),
    ("bad-format", "error", "the file is not a valid file of its format"),
    ("bad-image", "error", "a texture image that cannot be decoded"),
    ("unreadable-input", "error", "the input cannot be read (missing, permissions, limits)"),
    ("bad-input", "error", "the input was refused for another reason the message gives"),
    ("usage", "error", "an option does not fit this input (an unknown clip, for example)"),
    ("unwritable-output", "error", "an output file cannot be written"),
    ("output-collision", "error",
     "an output file another input of the batch wrote; not replaced"),
    ("time-limit", "error",
     "the conversion took longer than its time limit; its worker was replaced"),
    ("memory-limit", "error", "the conversion needed more memory than its limit"),
    ("worker-crashed", "error", "the worker process died (a crash in native code, typically)"),
    ("worker-lost", "error", "the worker (or Dask) gave up on the task"),
    ("strict", "error", "the conversion gave warnings and --strict counts them as failures"),
    ("internal", "error", "an unexpected error in mm3d2x itself (please report it)"),
)


def failure_codes() -> frozenset[str]:
    """The codes an error object (single-file or batch) can carry."""
    return frozenset(c.name for c in REGISTRY.values() if c.area == FAILURE)


#: Warnings that never fail a ``--strict`` run: they say an option does nothing for an
#: output, which is no defect of the model.
NOT_STRICT: frozenset[str] = frozenset({"option-not-applicable"})


def renamed() -> dict[str, str]:
    """Earlier spelling → the code that replaced it."""
    return {old: code.name for code in REGISTRY.values() for old in code.replaces}


def markdown() -> str:
    """docs/report-codes.md: every code by area, then the earlier spellings."""
    lines = ["# Report codes", "",
             "Generated from `mm3d2x/codes.py` (`python -m mm3d2x.codes > docs/report-codes.md`).",
             "Every entry of a report carries one of these codes; the severity is fixed per code.",
             "The last area's codes are those of the error object: why an input failed.",
             ""]
    areas = list(dict.fromkeys(code.area for code in REGISTRY.values()))
    for area in areas:
        lines += [f"## {area[0].upper()}{area[1:]}", "", "| code | severity | meaning |", "|---|---|---|"]
        lines += [f"| `{c.name}` | {c.severity} | {c.meaning} |"
                  for c in REGISTRY.values() if c.area == area]
        lines.append("")
    return "\n".join(lines)


def renames_markdown() -> str:
    """The README's old → new table (one row per earlier spelling)."""
    rows = ["| old code | new code |", "|---|---|"]
    rows += [f"| `{old}` | `{new}` |" for old, new in sorted(renamed().items())]
    return "\n".join(rows)


if __name__ == "__main__":
    sys.stdout.write(markdown())
