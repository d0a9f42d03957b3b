"""The MM3D codec: bytes ⇄ scene graph (reads format 1.0–1.7, writes 1.7)."""

from __future__ import annotations

import dataclasses
from pathlib import Path

from ..options import Options
from ..report import Report
from ..scene import Scene


def read_scene(
    source: Path | bytes, *, options: Options, report: Report, base_dir: Path | None
) -> Scene:
    """Decode an MM3D file (path or bytes) into a scene; textures resolved from
    ``base_dir`` then ``options.texture_dir``."""
    from .read.reader import read_mm3d

    return read_mm3d(source, base_dir=base_dir, texture_dirs=options.texture_dir, report=report)


def write_scene(scene: Scene, path: Path, *, options: Options, report: Report) -> None:
    """Encode a scene as MM3D 1.7 and write it atomically (``options.scale`` applied,
    only the clips ``options.clips`` selects)."""
    from ..scene import scaled
    from .write.writer import write_mm3d

    if options.clips is not None:
        chosen = {id(clip) for _, clip in scene.select_clips(options.clips)}
        scene = dataclasses.replace(
            scene,
            skeletal_clips=[c for c in scene.skeletal_clips if id(c) in chosen],
            frame_clips=[c for c in scene.frame_clips if id(c) in chosen],
        )
    if options.scale != 1.0:
        scene = scaled(scene, options.scale)
    write_mm3d(scene, path, report=report)
