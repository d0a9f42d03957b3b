"""Report entries for scene content that neither glTF nor USD holds, written once for
both writers (each adds what only its own format lacks)."""

from __future__ import annotations

import numpy as np

from .report import Report
from .scene import Scene


def editor_data_pieces(scene: Scene) -> list[str]:
    """The editor-only state a glTF or USD output leaves out, one phrase per kind."""
    ed = scene.editor
    pieces = []
    if ed.projections:
        pieces.append(f"{len(ed.projections)} texture projection(s)")
    if ed.canvas_backgrounds:
        pieces.append(f"{len(ed.canvas_backgrounds)} canvas background image(s)")
    if ed.unknown_sections:
        pieces.append(f"{len(ed.unknown_sections)} unknown section(s)")
    flags = {"vertex": ed.vertex_flags, "triangle": ed.triangle_flags, "group": ed.group_flags,
             "joint": ed.joint_flags, "point": ed.point_flags}
    hidden = [k for k, v in flags.items() if np.any(np.asarray(v) & 1)]
    selected = [k for k, v in flags.items() if np.any(np.asarray(v) & 2)]
    if hidden:
        pieces.append("hidden flags (" + ", ".join(hidden) + "; hidden items are exported)")
    if selected:
        pieces.append("selection (" + ", ".join(selected) + ")")
    return pieces


def report_not_kept(scene: Scene, report: Report, *, blending: str) -> None:
    """Editor data, corner colours and additive blending, which the output cannot hold;
    ``blending`` says how the output's materials blend (for the message)."""
    pieces = editor_data_pieces(scene)
    if pieces:
        report.info("editor-data-dropped", "editor data not written: " + "; ".join(pieces))
    if scene.corner_colors is not None:
        report.warn("corner-colors-dropped", "triangle corner colours dropped")
    if any(m.additive for m in scene.materials):
        report.warn("additive-blend-dropped", f"additive blending dropped: {blending}")
