"""``--split-clips``: beside ``OUT.ext``, one file per clip, ``OUT.CLIP.ext``, holding
the model and that clip alone; all of them appear together or none does."""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from pathlib import Path

from .atomic import staged_output
from .naming import unique_clip_names, unique_file_names
from .outputs import side_file_names
from .scene import Scene


def clip_file_names(output: Path, scene: Scene) -> dict[str, str]:
    """Clip id → file name (beside ``output``) of its own file: the output's stem, the
    clip's unique name (its id when the name is empty) and the output's extension,
    made file-safe and unique (case-insensitively, the output's own name included)."""
    output = Path(output)
    clips = list(scene.clips())
    names = unique_clip_names(clips)
    wanted = [output.name] + [f"{output.stem}.{names[cid] or cid}{output.suffix}"
                              for cid, _ in clips]
    files = unique_file_names(wanted)[1:]
    return {cid: name for (cid, _), name in zip(clips, files, strict=True)}


def clip_paths(output: Path, scene: Scene) -> list[Path]:
    """The clip files (beside ``output``) that ``--split-clips`` writes for ``scene``."""
    output = Path(output)
    return [output.with_name(name) for name in clip_file_names(output, scene).values()]


def only_clip(scene: Scene, clip_id: str) -> Scene:
    """A shallow copy of ``scene`` keeping the one clip ``clip_id``."""
    _, chosen = scene.find_clip(clip_id)
    return dataclasses.replace(
        scene,
        skeletal_clips=[c for c in scene.skeletal_clips if c is chosen],
        frame_clips=[c for c in scene.frame_clips if c is chosen],
    )


def write_with_clip_files(scene: Scene, output: Path,
                          write_one: Callable[[Scene, Path], None]) -> list[Path]:
    """Write ``scene`` to ``output`` and each clip to its own file beside it with
    ``write_one(scene, path)``, in one all-or-nothing step that replaces the side files
    of every one of them. Returns the clip files. The caller has checked them (with
    :func:`mm3d2x.outputs.check_outputs`'s ``clip_files``) against the inputs."""
    output = Path(output)
    names = clip_file_names(output, scene)
    owned = side_file_names(output)
    for name in names.values():
        owned += side_file_names(output.with_name(name))
    with staged_output(output, replaces=owned) as stage:
        write_one(scene, stage.file(output.name))
        for cid, name in names.items():
            write_one(only_clip(scene, cid), stage.file(name))
    return [output.with_name(name) for name in names.values()]
