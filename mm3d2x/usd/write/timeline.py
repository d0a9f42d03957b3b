"""Where every clip lives on the USD timeline, and the clip table that says so.

Timeline layout (``usd_clips="timeline"``): the chosen clips are laid end to end in
scene order, each starting on a whole time code and separated from the previous one by
a gap of at least one frame (of either clip), so one clip's end sample (at its T) never
shares a time code with the next clip's first sample. Variant layout
(``usd_clips="variants"``): every clip starts at time code 0 inside its own variant.

Time codes per second: when every clip's fps is a whole number, their least common
multiple if that is at most 1000 (every frame then lands on a whole time code);
otherwise 1000. Frame f of a clip is at ``startTimeCode + (f / fps) · timeCodesPerSecond``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from ... import anim
from ...report import Report
from ...scene import Clip, Scene

#: Time codes per second used when clip rates do not share a small whole multiple.
FALLBACK_TIME_CODES_PER_SECOND = 1000.0
#: Time codes per second of a stage without clips.
DEFAULT_TIME_CODES_PER_SECOND = 24.0


@dataclass
class ClipPlacement:
    """One clip's range on the timeline (time codes, end inclusive: the sample at T)."""

    clip_id: str
    clip: Clip
    fps: float
    frame_count: int
    start: float
    end: float
    loop: bool
    effective_loop: bool
    variant: str | None = None
    #: Path of the clip's own SkelAnimation (``usd_clips="per-prim"``).
    animation: str | None = None


@dataclass
class Timeline:
    """All placements plus the stage's time settings."""

    time_codes_per_second: float
    placements: list[ClipPlacement]

    @property
    def start(self) -> float:
        return min((p.start for p in self.placements), default=0.0)

    @property
    def end(self) -> float:
        return max((p.end for p in self.placements), default=0.0)

    def frame_interval(self, placement: ClipPlacement) -> float:
        """Time codes between two frames of a clip."""
        return self.time_codes_per_second / placement.fps


def choose_time_codes_per_second(rates: list[float]) -> float:
    """LCM of whole rates when ≤ 1000, else 1000 (24 when there are no clips)."""
    if not rates:
        return DEFAULT_TIME_CODES_PER_SECOND
    if all(float(r).is_integer() and r >= 1 for r in rates):
        multiple = 1
        for r in rates:
            multiple = math.lcm(multiple, int(r))
            if multiple > FALLBACK_TIME_CODES_PER_SECOND:
                return FALLBACK_TIME_CODES_PER_SECOND
        return float(multiple)
    return FALLBACK_TIME_CODES_PER_SECOND


def layout_clips(
    scene: Scene,
    clips: list[tuple[str, Clip]],
    *,
    variants: bool,
    legacy_loop: bool,
    variant_names: list[str] | None = None,
    report: Report | None = None,
) -> Timeline:
    """Place ``clips`` (id, clip) on one timeline, or each at 0 in its own variant."""
    rates = [anim.clip_fps(c, report) for _, c in clips]
    tcps = choose_time_codes_per_second(rates)
    placements: list[ClipPlacement] = []
    cursor = 0.0
    previous_fps: float | None = None
    for index, ((cid, clip), fps) in enumerate(zip(clips, rates, strict=False)):
        frame_count = max(int(clip.frame_count), 0)
        length = anim.clip_duration(clip) * tcps if frame_count else 0.0
        if variants:
            start = 0.0
        else:
            if previous_fps is not None:
                gap = max(tcps / previous_fps, tcps / fps)
                start = float(math.ceil(cursor + gap))
            else:
                start = 0.0
            cursor = start + length
            previous_fps = fps
        placements.append(
            ClipPlacement(
                clip_id=cid,
                clip=clip,
                fps=fps,
                frame_count=frame_count,
                start=start,
                end=start + length,
                loop=bool(clip.loop),
                effective_loop=bool(anim.effective_loop(scene, clip, legacy_loop=legacy_loop)),
                variant=variant_names[index] if variant_names else None,
            )
        )
    return Timeline(tcps, placements)


def clip_table(timeline: Timeline) -> dict[str, dict[str, object]]:
    """The ``mm3d2x.clips`` dictionary of the root layer's customLayerData."""
    table: dict[str, dict[str, object]] = {}
    for p in timeline.placements:
        entry: dict[str, object] = {
            "name": p.clip.name,
            "kind": p.clip.kind,
            "startTimeCode": float(p.start),
            "endTimeCode": float(p.end),
            "fps": float(p.fps),
            "frameCount": int(p.frame_count),
            "loop": bool(p.loop),
            "effectiveLoop": bool(p.effective_loop),
        }
        if p.variant is not None:
            entry["variant"] = p.variant
        if p.animation is not None:
            entry["animation"] = p.animation
        table[p.clip_id] = entry
    return table
