"""What an output owns, and the rule that it never overwrites an input.

An output ``OUT.ext`` may come with side files: a ``.gltf``'s buffer ``OUT.bin`` and the
texture images of ``.gltf``, ``.usda``/``.usdc``/``.usd`` and ``.mm3d`` outputs in
``OUT_textures/``. Their names derive from the output's alone (never from a texture's
stored path), so they are deterministic, belong to that output and are replaced with it;
no other file is created or replaced. Before anything is written, :func:`check_outputs`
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


def check_outputs(outputs: Iterable[Path], inputs: Sequence[Path], *,
                  report: Path | None = None) -> None:
    """Raise :class:`~mm3d2x.report.UsageError` when an output, one of its side files
    (its texture folder included) or the report would be one of ``inputs``."""
    input_keys = {_key(p): p for p in inputs}
    owned: list[tuple[Path, Path]] = []
    for output in outputs:
        owned += [(output, p) for p in side_paths(output)]
    if report is not None:
        owned.append((Path(report), Path(report)))
    for output, path in owned:
        key = _key(path)
        for input_key, input_path in input_keys.items():
            inside = input_key == key or input_key.startswith(key.rstrip(os.sep) + os.sep)
            if not inside:
                continue
            if path == output:
                what = "the report" if report is not None and path == Path(report) else "the output"
                raise ClobberError(f"{what} {str(path)!r} would replace the input file "
                                   f"{str(input_path)!r}; choose another name",
                                   output=output, file=str(path))
            raise ClobberError(f"the output {str(output)!r} would write {str(path)!r}, which "
                               f"would replace the input file {str(input_path)!r}; choose "
                               "another output name", output=output, file=str(output))
