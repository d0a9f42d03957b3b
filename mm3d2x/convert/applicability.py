"""Which option can affect which format, and the warning for an option given where it
has no effect. The table itself is declared with each option (``formats`` in
:mod:`mm3d2x.options`); this module only reads it."""

from __future__ import annotations

from collections.abc import Iterable
from pathlib import Path

from ..options import Options, affected_formats, flag_of, stage_of
from ..report import Report


def _extensions(names: Iterable[str | Path]) -> set[str]:
    out = set()
    for name in names:
        text = str(name)
        out.add(text.lower() if text.startswith(".") else Path(text).suffix.lower())
    return out


def ineffective_options(options: Options, *, inputs: Iterable[str | Path] = (),
                        outputs: Iterable[str | Path] = ()) -> list[str]:
    """Options given (not at their default) that affect none of ``inputs`` (read
    options) or none of ``outputs`` (scene and write options). A batch over several
    output formats passes them all: only an option that affects none is listed."""
    ins, outs = _extensions(inputs), _extensions(outputs)
    found = []
    for name in options.given():
        reach = ins if stage_of(name) == "read" else outs
        if not (affected_formats(name) & reach):
            found.append(name)
    return found


def report_ineffective_options(options: Options, report: Report, *,
                               inputs: Iterable[str | Path] = (),
                               outputs: Iterable[str | Path] = ()) -> None:
    """One warning naming the options that have no effect here (never an error): read
    options that affect none of ``inputs``, the others none of ``outputs``."""
    ins, outs = sorted(_extensions(inputs)), sorted(_extensions(outputs))
    names = ineffective_options(options, inputs=ins, outputs=outs)
    for stage_names, where in (
        ([n for n in names if stage_of(n) == "read"],
         f"{', '.join(ins)} inputs" if ins else "writing"),
        ([n for n in names if stage_of(n) != "read"],
         f"{', '.join(outs)} outputs" if outs else "reading"),
    ):
        if stage_names:
            verb = "does" if len(stage_names) == 1 else "do"
            report.warn("option-not-applicable", f"{', '.join(flag_of(n) for n in stage_names)} "
                        f"{verb} not apply to {where}; ignored")
