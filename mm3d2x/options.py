"""Options shared by the command line, :func:`mm3d2x.convert` and the backends.

The CLI flag ``--some-option`` is the keyword ``some_option`` here and in the API.
"""

from __future__ import annotations

from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Any, Literal

from .report import UsageError
from .units import meters_per_unit

NormalsMode = Literal["final", "vn"]
VertexAnimMode = Literal["step", "linear", "none"]
UsdClipLayout = Literal["timeline", "variants", "per-prim"]
MeshCompression = Literal["none", "draco", "meshopt"]
UpAxisOption = Literal["auto", "y", "z"]


#: Options only some outputs use: name → (the output backends that do, the CLI flag).
OUTPUT_ONLY: dict[str, tuple[tuple[str, ...], str]] = {
    "quantize": (("gltf",), "--quantize"),
    "compress": (("gltf",), "--compress"),
    "usd_frame_normals": (("usd",), "--no-usd-frame-normals"),
    "units": (("gltf", "usd"), "--units"),
}


@dataclass
class Options:
    """Every conversion option, with its default."""

    #: Multiply positions (and joint/point translations) by this factor.
    scale: float = 1.0
    #: The source's up axis: ``auto`` (what the file declares; MM3D declares Y), ``y``
    #: or ``z`` (turned to Y-up, once).
    up_axis: UpAxisOption = "auto"
    #: What one model unit is: ``m``, ``cm``, ``mm``, ``in``, ``ft`` or metres per unit
    #: (None: what the source declares, else metres). glTF outputs are scaled to
    #: metres; USD outputs keep the numbers and set metersPerUnit.
    units: str | float | None = None
    #: Also write one file per clip beside the output (``OUT.CLIP.ext``).
    split_clips: bool = False
    #: Corner normals to export: the editor's blended ``final`` or the exporters' ``vn``.
    normals: NormalsMode = "final"
    #: Also write NORMAL morph targets for frame clips (glTF).
    morph_normals: bool = False
    #: How frame clips are written (glTF): stepped, interpolated or not at all.
    vertex_anim: VertexAnimMode = "step"
    #: Clip selectors (ids, names, ``skeletal:NAME`` / ``frame:NAME``); None = all.
    clips: list[str] | None = None
    #: Extra folders searched for textures after the model's own folder.
    texture_dir: list[Path] = field(default_factory=list)
    #: Loop pre-1.7 clips, as the program that wrote them did.
    legacy_loop: bool = True
    #: Frame rate used when resampling foreign animations (glTF/USD import).
    fps: float = 30.0
    #: glTF: store vertex data as KHR_mesh_quantization integers.
    quantize: bool = False
    #: glTF: compress mesh geometry (``draco``: KHR_draco_mesh_compression) or every
    #: vertex, index and animation buffer (``meshopt``: EXT_meshopt_compression).
    compress: MeshCompression = "none"
    #: USD: all clips on one timeline, one variant per clip, or the timeline with one
    #: SkelAnimation prim per skeletal clip (``per-prim``).
    usd_clips: UsdClipLayout = "timeline"
    #: USD: sample the mesh normals during frame clips (off: the mesh holds no
    #: normals when frame clips are written; consumers compute them).
    usd_frame_normals: bool = True
    #: USD stage metersPerUnit: an alias of ``units`` given as a number (not both).
    meters_per_unit: float = 1.0
    #: USD: hold stepped values with a duplicate sample just before the next frame.
    usd_step_hold: bool = True
    #: usdz: also satisfy ARKit's packaging rules.
    arkit: bool = False

    def not_applicable(self, output_format: str) -> list[str]:
        """The given (non-default) options that an output of ``output_format`` (the
        backend: "gltf", "usd", "mm3d") does not use, as CLI flags."""
        defaults = Options()
        return [flag for name, (formats, flag) in OUTPUT_ONLY.items()
                if output_format not in formats and getattr(self, name) != getattr(defaults, name)]

    @classmethod
    def from_kwargs(cls, **kwargs: Any) -> Options:
        """Build options from keyword arguments, rejecting unknown names."""
        known = {f.name for f in fields(cls)}
        unknown = sorted(set(kwargs) - known)
        if unknown:
            raise UsageError(f"unknown option(s): {', '.join(unknown)}")
        opts = cls(**kwargs)
        opts.validate()
        return opts

    def validate(self) -> None:
        if not (self.scale > 0 and self.scale < float("inf")):
            raise UsageError(f"scale must be a positive number, not {self.scale!r}")
        if self.normals not in ("final", "vn"):
            raise UsageError(f"normals must be 'final' or 'vn', not {self.normals!r}")
        if self.vertex_anim not in ("step", "linear", "none"):
            raise UsageError(f"vertex_anim must be step, linear or none, not {self.vertex_anim!r}")
        if self.usd_clips not in ("timeline", "variants", "per-prim"):
            raise UsageError("usd_clips must be timeline, variants or per-prim, not "
                             f"{self.usd_clips!r}")
        if self.compress not in ("none", "draco", "meshopt"):
            raise UsageError(f"compress must be none, draco or meshopt, not {self.compress!r}")
        if self.quantize and self.compress == "draco":
            raise UsageError("--quantize and --compress draco exclude each other: Draco "
                             "quantises the geometry it compresses")
        if not (self.fps > 0 and self.fps < float("inf")):
            raise UsageError(f"fps must be a positive number, not {self.fps!r}")
        if not (self.meters_per_unit > 0):
            raise UsageError("meters_per_unit must be positive")
        if self.up_axis not in ("auto", "y", "z"):
            raise UsageError(f"up_axis must be auto, y or z, not {self.up_axis!r}")
        if self.units is not None:
            if self.meters_per_unit != 1.0:
                raise UsageError("give --units or --meters-per-unit (its alias), not both")
            meters_per_unit(self.units)  # raises on a bad value
        if isinstance(self.texture_dir, (str, Path)):
            self.texture_dir = [Path(self.texture_dir)]
        self.texture_dir = [Path(p) for p in self.texture_dir]
        if isinstance(self.clips, str):
            self.clips = [c for c in self.clips.split(",") if c]

    def unit_meters(self, declared: float | None) -> float:
        """Metres per model unit: ``units`` (or its alias ``meters_per_unit``), else what
        the source declares, else 1."""
        if self.units is not None:
            return meters_per_unit(self.units)
        if self.meters_per_unit != 1.0:
            return float(self.meters_per_unit)
        return float(declared) if declared else 1.0
