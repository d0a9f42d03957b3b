"""Scene-level transforms the conversion layer applies once, between reading and
writing: clip selection, the up axis, then scale. Each is a function ``(scene, options, report) →
scene`` that returns its input untouched when its option is at the default, and never
changes the caller's scene. A later transform (an up-axis change, units) is one more
function and one more entry in :data:`TRANSFORMS`."""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from typing import NamedTuple

from .. import orientation
from ..options import SceneOptions
from ..report import Report, UsageError
from ..scene import Scene, scaled


class Transform(NamedTuple):
    """One scene transform and the option that drives it."""

    option: str
    apply: Callable[[Scene, SceneOptions, Report], Scene]


def select_clips(scene: Scene, options: SceneOptions, report: Report) -> Scene:
    """Only the clips ``options.clips`` selects, in scene order."""
    if options.clips is None:
        return scene
    try:
        chosen = {id(clip) for _, clip in scene.select_clips(options.clips)}
    except KeyError as exc:
        raise UsageError(str(exc.args[0])) from exc
    return dataclasses.replace(
        scene,
        skeletal_clips=[c for c in scene.skeletal_clips if id(c) in chosen],
        frame_clips=[c for c in scene.frame_clips if id(c) in chosen],
    )


def stand_up(scene: Scene, options: SceneOptions, report: Report) -> Scene:
    """The scene in the Y-up convention (``--up-axis``; see
    :func:`mm3d2x.orientation.stand_up`): a Z-up source is turned once."""
    return orientation.stand_up(scene, options.up_axis, report)


def scale_scene(scene: Scene, options: SceneOptions, report: Report) -> Scene:
    """Every length multiplied by ``options.scale`` (see :func:`mm3d2x.scene.scaled`)."""
    return scene if options.scale == 1.0 else scaled(scene, options.scale)


#: The transforms in the order they are applied.
TRANSFORMS: tuple[Transform, ...] = (
    Transform("clips", select_clips),
    Transform("up_axis", stand_up),
    Transform("scale", scale_scene),
)


def apply_transforms(scene: Scene, options: SceneOptions, report: Report) -> Scene:
    """``scene`` after every transform of :data:`TRANSFORMS`."""
    for transform in TRANSFORMS:
        scene = transform.apply(scene, options, report)
    return scene
