"""Bounded cost: what an input may claim or imply before it is refused.

A small file can describe a huge amount of work: 30,000 frames of 2,000 joints baked
per frame, a key time of 1e9 seconds resampled at 30 fps, a 16,000-joint chain, a
329 KB PNG of 169 megapixels, an accessor that claims a billion elements without data.
Each of these is checked against a :class:`Limits` field before the memory is taken,
and refused with a :class:`LimitError` (exit 1) naming the option that raises it.
The defaults let every model of ``make bench`` convert; SECURITY.md lists them.

The limits of the current read or write are set with :func:`applied` (the API does
this) and read anywhere with :func:`current`, so deep code needs no extra parameter.
"""

from __future__ import annotations

import contextvars
import math
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass, fields

import numpy as np

from .report import InputError, UsageError
from .scene import Scene


class LimitError(InputError):
    """The input claims or implies more than a limit allows."""


@dataclass(frozen=True)
class Limits:
    """Every limit, with its default. The CLI flag is ``--`` + the name with dashes."""

    #: Frames of one clip (after resampling a foreign animation).
    max_frames: int = 100_000
    #: Joints of a skeleton.
    max_joints: int = 10_000
    #: Samples a bake takes: frames × animated joints, summed over the clips.
    max_samples: int = 20_000_000
    #: Depth of the joint (or node) hierarchy.
    max_joint_depth: int = 1_000
    #: Elements an array may claim without data behind it (glTF accessors without a
    #: bufferView) and corner pairs the normal smoothing compares.
    max_elements: int = 200_000_000
    #: Pixels of one texture image, read from its header before decoding.
    max_image_pixels: int = 1 << 26
    #: Bytes of one output (all its files together).
    max_output_size: int = 8 << 30

    @classmethod
    def from_kwargs(cls, **kwargs: int | None) -> Limits:
        """Limits from keyword arguments; None keeps the default."""
        known = {f.name for f in fields(cls)}
        unknown = sorted(set(kwargs) - known)
        if unknown:
            raise UsageError(f"unknown limit(s): {', '.join(unknown)}")
        limits = cls(**{k: v for k, v in kwargs.items() if v is not None})
        limits.validate()
        return limits

    def validate(self) -> None:
        for f in fields(self):
            value = getattr(self, f.name)
            if not isinstance(value, int) or isinstance(value, bool) or value <= 0:
                raise UsageError(f"{f.name} must be a positive integer, not {value!r}")

    def check(self, name: str, value: float, what: str, *, file: str | None = None,
              section: str | None = None) -> None:
        """Raise :class:`LimitError` when ``value`` (maybe inf or NaN) exceeds the
        limit ``name``."""
        limit = getattr(self, name)
        if math.isfinite(value) and value <= limit:
            return
        shown = f"{value:.4g}" if isinstance(value, float) else str(value)
        raise LimitError(f"{what} is {shown}, over the limit of {limit} "
                         f"(--{name.replace('_', '-')} raises it)", file=file, section=section)


_DEFAULT = Limits()
_CURRENT: contextvars.ContextVar[Limits] = contextvars.ContextVar(
    "mm3d2x_limits", default=_DEFAULT)  # noqa: B039 - Limits is frozen


def current() -> Limits:
    """The limits of the read or write in progress (the defaults outside one)."""
    return _CURRENT.get()


@contextmanager
def applied(limits: Limits) -> Iterator[Limits]:
    """Make ``limits`` the :func:`current` ones inside the block."""
    token = _CURRENT.set(limits)
    try:
        yield limits
    finally:
        _CURRENT.reset(token)


def parent_depths(parents: np.ndarray) -> np.ndarray:
    """(N,) depth of every node below its root, in linear time; raises ValueError on a
    parent cycle (``parents`` holds -1 for roots and valid indices otherwise)."""
    # Python lists while walking (element access on numpy arrays costs several times more).
    links = [int(p) for p in parents.tolist()]
    count = len(links)
    depth = [-1] * count
    on_path = [False] * count
    for start in range(count):
        path: list[int] = []
        j = start
        while j >= 0 and depth[j] < 0:
            if on_path[j]:
                raise ValueError(f"nodes {sorted(path[path.index(j):])} form a parent cycle")
            on_path[j] = True
            path.append(j)
            j = links[j]
        base = -1 if j < 0 else depth[j]
        for k in reversed(path):
            base += 1
            depth[k] = base
            on_path[k] = False
    return np.array(depth, dtype=np.int64)


def check_scene(scene: Scene, limits: Limits | None = None, *, file: str | None = None) -> None:
    """Refuse a scene whose skeleton or clips exceed ``limits`` (default: current)."""
    limits = limits or current()
    joints = len(scene.joints)
    limits.check("max_joints", joints, "the joint count", file=file, section="joints")
    if joints:
        from .anim import joint_parents

        depth = parent_depths(joint_parents(scene))
        limits.check("max_joint_depth", int(depth.max()) + 1, "the joint hierarchy's depth",
                     file=file, section="joints")
    samples = 0
    for clip_id, clip in scene.clips():
        frames = float(clip.frame_count)
        limits.check("max_frames", frames, f"clip {clip_id}'s frame count", file=file,
                     section="animations")
        animated = len(getattr(clip, "keys", {}) or {})
        samples += int(frames) * max(animated, 1 if not hasattr(clip, "keys") else 0)
    limits.check("max_samples", samples, "frames × animated joints over all clips", file=file,
                 section="animations")
