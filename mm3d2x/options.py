"""Options shared by the command line, :func:`mm3d2x.convert` and the backends.

The CLI flag ``--some-option`` is the keyword ``some_option`` here and in the API.

Options come in three groups, by the stage that uses them: :class:`ReadOptions`
(readers), :class:`SceneOptions` (the conversion layer's scene transforms) and
:class:`WriteOptions` (writers). :class:`Options` is all of them in one flat object, as
the API and the CLI take them. Adding an option is one field in its group, declared
with :func:`option`: its default, which formats it affects and how it is checked.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import MISSING, Field, dataclass, field, fields
from pathlib import Path
from typing import Any, Literal, TypeVar

from .report import UsageError
from .units import meters_per_unit

NormalsMode = Literal["final", "vn"]
VertexAnimMode = Literal["step", "linear", "none"]
UsdClipLayout = Literal["timeline", "variants", "per-prim"]
MeshCompression = Literal["none", "draco", "meshopt"]
UpAxisOption = Literal["auto", "y", "z"]

#: Extensions of each output format family, for the applicability of options.
MM3D = frozenset({".mm3d"})
GLTF = frozenset({".glb", ".gltf"})
USD = frozenset({".usd", ".usda", ".usdc", ".usdz"})
USDZ = frozenset({".usdz"})
EVERY_FORMAT = MM3D | GLTF | USD
#: Inputs whose animations are resampled on import (foreign clips).
RESAMPLED_INPUTS = GLTF | USD

T = TypeVar("T")


def option(default: Any = MISSING, *, formats: frozenset[str] = EVERY_FORMAT,
           check: Callable[[Any], str | None] | None = None,
           default_factory: Callable[[], Any] | None = None) -> Any:
    """Declare one option: its default, the formats it affects (input formats for read
    options, output formats for the others) and ``check``, which returns what is wrong
    with a value (None when it is fine)."""
    meta = {"formats": formats, "check": check}
    if default_factory is not None:
        return field(default_factory=default_factory, metadata=meta)
    return field(default=default, metadata=meta)


def _positive(value: Any) -> str | None:
    ok = isinstance(value, (int, float)) and not isinstance(value, bool) and 0 < value < math.inf
    return None if ok else f"must be a positive number, not {value!r}"


def _units(value: Any) -> str | None:
    if value is None:
        return None
    try:
        meters_per_unit(value)
    except UsageError as exc:
        return str(exc).removeprefix("units ")
    return None


def _one_of(*choices: str) -> Callable[[Any], str | None]:
    def check(value: Any) -> str | None:
        return None if value in choices else f"must be {' or '.join(choices)}, not {value!r}"
    return check


@dataclass(kw_only=True)
class ReadOptions:
    """What readers take."""

    #: Extra folders searched for textures after the model's own folder.
    texture_dir: list[Path] = option(default_factory=list)
    #: Frame rate used when resampling foreign animations (glTF/USD import).
    fps: float = option(30.0, formats=RESAMPLED_INPUTS, check=_positive)


@dataclass(kw_only=True)
class SceneOptions:
    """What the conversion layer's scene transforms take (applied once, before writing)."""

    #: Multiply every length (positions, joint/point translations, keys) by this factor.
    scale: float = option(1.0, check=_positive)
    #: Clip selectors (ids, names, ``skeletal:NAME`` / ``frame:NAME``); None = all.
    clips: list[str] | None = option(None)
    #: The source's up axis: ``auto`` (what the file declares; MM3D declares none: Y),
    #: ``y`` or ``z`` (turned to Y-up, once).
    up_axis: UpAxisOption = option("auto", check=_one_of("auto", "y", "z"))
    #: What one model unit is: ``m``, ``cm``, ``mm``, ``in``, ``ft`` or metres per unit
    #: (None: what the source declares, else metres). glTF outputs are scaled to
    #: metres; USD outputs keep the numbers and declare metersPerUnit.
    units: str | float | None = option(None, formats=GLTF | USD, check=_units)
    #: Also write one file per clip beside the output (``OUT.CLIP.ext``).
    split_clips: bool = option(False)


@dataclass(kw_only=True)
class WriteOptions:
    """What writers take."""

    #: Corner normals to export: the editor's blended ``final`` or the exporters' ``vn``.
    normals: NormalsMode = option("final", formats=GLTF | USD, check=_one_of("final", "vn"))
    #: Also write NORMAL morph targets for frame clips (glTF).
    morph_normals: bool = option(False, formats=GLTF)
    #: How frame clips are written (glTF): stepped, interpolated or not at all.
    vertex_anim: VertexAnimMode = option("step", formats=GLTF,
                                         check=_one_of("step", "linear", "none"))
    #: Loop pre-1.7 clips, as the program that wrote them did (baked outputs; an MM3D
    #: output keeps the stored loop bits).
    legacy_loop: bool = option(True, formats=GLTF | USD)
    #: glTF: store vertex data as KHR_mesh_quantization integers.
    quantize: bool = option(False, formats=GLTF)
    #: glTF: compress mesh geometry (``draco``: KHR_draco_mesh_compression).
    compress: MeshCompression = option("none", formats=GLTF, check=_one_of("none", "draco", "meshopt"))
    #: USD: all clips on one timeline, one variant per clip, or the timeline with one
    #: SkelAnimation prim per skeletal clip (``per-prim``).
    usd_clips: UsdClipLayout = option("timeline", formats=USD,
                                      check=_one_of("timeline", "variants", "per-prim"))
    #: USD: sample the mesh normals during frame clips (off: the mesh holds no
    #: normals when frame clips are written; consumers compute them).
    usd_frame_normals: bool = option(True, formats=USD)
    #: USD stage metersPerUnit.
    #: Metres per model unit: an alias of ``units`` given as a number (not both).
    meters_per_unit: float = option(1.0, formats=GLTF | USD, check=_positive)
    #: USD: hold stepped values with a duplicate sample just before the next frame.
    usd_step_hold: bool = option(True, formats=USD)
    #: usdz: also satisfy ARKit's packaging rules.
    arkit: bool = option(False, formats=USDZ)


def _pick(cls: type[T], source: object) -> T:
    return cls(**{f.name: getattr(source, f.name) for f in fields(cls)})  # type: ignore[arg-type]


@dataclass(kw_only=True)
class Options(WriteOptions, SceneOptions, ReadOptions):
    """Every conversion option, with its default (the flat form the API and CLI take)."""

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
        """Normalise list-valued options and raise :class:`UsageError` on a bad value."""
        if isinstance(self.texture_dir, (str, Path)):
            self.texture_dir = [Path(self.texture_dir)]
        self.texture_dir = [Path(p) for p in self.texture_dir]
        if isinstance(self.clips, str):
            self.clips = [c for c in self.clips.split(",") if c]
        for f in fields(self):
            check = f.metadata.get("check")
            problem = check(getattr(self, f.name)) if check else None
            if problem:
                raise UsageError(f"{f.name} {problem}")
        if self.quantize and self.compress == "draco":
            raise UsageError("--quantize and --compress draco exclude each other: Draco "
                             "quantises the geometry it compresses")
        if self.units is not None and self.meters_per_unit != 1.0:
            raise UsageError("give --units or --meters-per-unit (its alias), not both")

    def unit_meters(self, declared: float | None) -> float:
        """Metres per model unit: ``units`` (or its alias ``meters_per_unit``), else what
        the source declares, else 1."""
        if self.units is not None:
            return meters_per_unit(self.units)
        if self.meters_per_unit != 1.0:
            return float(self.meters_per_unit)
        return float(declared) if declared else 1.0

    def given(self) -> list[str]:
        """Names of the options whose value differs from the default."""
        return [f.name for f in fields(self) if getattr(self, f.name) != default_of(f)]

    def for_reading(self) -> ReadOptions:
        return _pick(ReadOptions, self)

    def for_scene(self) -> SceneOptions:
        return _pick(SceneOptions, self)

    def for_writing(self) -> WriteOptions:
        return _pick(WriteOptions, self)


def default_of(f: Field[Any]) -> Any:
    """The default value of an option field."""
    if f.default_factory is not MISSING:
        return f.default_factory()
    return f.default


def affected_formats(name: str) -> frozenset[str]:
    """Extensions an option can affect (input extensions for read options)."""
    for f in fields(Options):
        if f.name == name:
            return frozenset(f.metadata["formats"])
    raise KeyError(name)


def flag_of(name: str) -> str:
    """The command-line flag of an option (``--no-…`` for one that is on by default)."""
    for f in fields(Options):
        if f.name == name:
            negated = f.default is True
            return ("--no-" if negated else "--") + name.replace("_", "-")
    raise KeyError(name)


def stage_of(name: str) -> Literal["read", "scene", "write"]:
    """Which stage takes an option."""
    for cls, stage in ((ReadOptions, "read"), (SceneOptions, "scene"), (WriteOptions, "write")):
        if name in {f.name for f in fields(cls)}:
            return stage  # type: ignore[return-value]
    raise KeyError(name)
