"""What an output owns, and the rule that it never overwrites an input.

An output ``OUT.ext`` may come with side files: a ``.gltf``'s buffer ``OUT.bin`` and the
texture images of ``.gltf``, ``.usda``/``.usdc``/``.usd`` and ``.mm3d`` outputs in
``OUT_textures/``. Their names derive from the output's alone (never from a texture's
stored path), so they are deterministic, belong to that output and are replaced with it as a
whole (after a write, ``OUT_textures/`` holds exactly that write's images); no other
file is created or replaced. The clip files of ``--split-clips`` are outputs of their
own, with their own side files. Before anything is written, :func:`check_outputs`
refuses (usage error) an output, side file or report that would be the input or a file
the input references.
"""

from __future__ import annotations

import os
from collections.abc import Iterable, Sequence
from pathlib import Path

from .naming import file_safe_name
from .report import UsageError
from .scene import Scene

#: Output suffixes whose textures are written beside them (``.usdz`` and ``.glb``
#: hold theirs inside).
_TEXTURES_BESIDE = {".gltf", ".usda", ".usdc", ".usd", ".mm3d"}


class ClobberError(UsageError):
    """An output, side file or report would replace an input; ``output`` is the output
    (or report) at fault."""

    def __init__(self, message: str, *, output: Path, file: str | None = None) -> None:
        super().__init__(message, file=file)
        self.output = output


def bin_name(output: Path) -> str:
    """File name of a ``.gltf`` output's buffer: ``OUT.bin``."""
    return file_safe_name(Path(output).stem, "model") + ".bin"


def texture_folder_name(output: Path) -> str:
    """Folder (relative to the output's) holding its texture files: ``OUT_textures``."""
    return file_safe_name(Path(output).stem, "model") + "_textures"


def side_paths(output: Path) -> list[Path]:
    """The output and every path it owns (the texture folder as a whole)."""
    output = Path(output)
    suffix = output.suffix.lower()
    owned = [output]
    if suffix == ".gltf":
        owned.append(output.with_name(bin_name(output)))
    if suffix in _TEXTURES_BESIDE:
        owned.append(output.with_name(texture_folder_name(output)))
    return owned


def scene_inputs(scene: Scene) -> list[Path]:
    """Every file a read scene came from: the model, the files it referenced."""
    paths = [] if scene.source.path is None else [Path(scene.source.path)]
    paths += [Path(p) for p in scene.source.referenced]
    paths += [Path(t.resolved) for t in scene.textures if t.resolved is not None]
    return paths


def _key(path: Path) -> str:
    return os.path.normcase(os.path.realpath(path))


def side_file_names(output: Path) -> list[str]:
    """Names (beside the output) of the side files and folder it owns, which a write of
    it replaces as a whole (:func:`mm3d2x.atomic.staged_output`'s ``replaces``)."""
    return [p.name for p in side_paths(output)[1:]]


def check_outputs(outputs: Iterable[Path], inputs: Sequence[Path], *,
                  report: Path | None = None, clip_files: Sequence[Path] = ()) -> None:
    """Raise :class:`~mm3d2x.report.UsageError` when an output, one of its side files
    (its texture folder included), one of its ``--split-clips`` ``clip_files`` (each
    with its own side files) or the report would be one of ``inputs``, or when the report
    would be one of the files the outputs write."""
    input_keys = {_key(p): p for p in inputs}
    owned: list[tuple[Path, Path, str]] = []  # (owner, path, what the owner is)
    for output in outputs:
        owned += [(output, p, "output") for p in side_paths(output)]
    for clip in clip_files:
        owned += [(Path(clip), p, "clip file") for p in side_paths(clip)]
    if report is not None:
        report = Path(report)
        report_key = _key(report)
        for owner, path, what in owned:
            if _inside(report_key, _key(path)):
                raise ClobberError(f"the report {str(report)!r} would replace {str(path)!r}, "
                                   f"which the {what} {str(owner)!r} writes; choose another "
                                   "name", output=report, file=str(report))
        owned.append((report, report, "report"))
    for owner, path, what in owned:
        key = _key(path)
        for input_key, input_path in input_keys.items():
            if not _inside(input_key, key):
                continue
            if path == owner:
                raise ClobberError(f"the {what} {str(path)!r} would replace the input file "
                                   f"{str(input_path)!r}; choose another name",
                                   output=owner, file=str(path))
            raise ClobberError(f"the {what} {str(owner)!r} would write {str(path)!r}, which "
                               f"would replace the input file {str(input_path)!r}; choose "
                               "another output name", output=owner, file=str(owner))


def _inside(key: str, owned_key: str) -> bool:
    """Whether the path ``key`` is the owned path ``owned_key`` or lies inside it."""
    return key == owned_key or key.startswith(owned_key.rstrip(os.sep) + os.sep)
