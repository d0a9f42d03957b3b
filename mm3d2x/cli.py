"""Command line: ``mm3d2x IN OUT [options]``, ``mm3d2x info FILE [--json]`` and
``mm3d2x preview MODEL OUT.png [options]`` and ``mm3d2x batch SRC… -o OUTDIR --to FMT,…``
(:mod:`mm3d2x.batch.cli`).

Exit codes: 0 success (warnings allowed), 1 bad input, 2 usage, 3 output not writable.
"""

from __future__ import annotations

import argparse
import dataclasses
import gc
import json
import sys
from collections.abc import Sequence
from dataclasses import fields
from pathlib import Path
from typing import Any

from . import __version__
from .api import BACKENDS, backend_for, convert_into, read
from .atomic import recording_writes, staged_output
from .confine import DEFAULT_MAX_FILE_SIZE
from .limits import Limits
from .options import Options
from .outputs import ClobberError, check_outputs
from .report import InputError, MM3DError, OutputError, Report, UsageError
from .terminal import json_printable, printable

EXIT_OK, EXIT_INPUT, EXIT_USAGE = 0, 1, 2  # an OutputError exits 3 (its exit_code)


class StrictError(MM3DError):
    """Warnings under ``--strict``: the output is written, the run fails."""

    code = "strict"


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> None:  # type: ignore[override]
        self.print_usage(sys.stderr)
        print(printable(f"{self.prog}: error: {message}"), file=sys.stderr)
        raise SystemExit(EXIT_USAGE)


def add_conversion_options(p: argparse.ArgumentParser) -> None:
    """The conversion options, shared by the single-file and the batch command."""
    g = p.add_argument_group("geometry")
    g.add_argument("--scale", type=float, default=1.0,
                   help="multiply every length by this explicit factor (default 1)")
    g.add_argument("--up-axis", choices=("auto", "y", "z"), default="auto",
                   help="the source's up axis: 'auto' (default) what the file declares (Y for "
                   "MM3D), 'z' turns a Z-up model (Cal3D, many MS3D) to stand on +Y")
    g.add_argument("--units", metavar="UNIT",
                   help="what one model unit is: m, cm, mm, in, ft or metres per unit "
                   "(default: what the file declares, else m); glTF outputs are scaled to "
                   "metres, USD outputs keep the numbers and set metersPerUnit "
                   "('mm3d2x info' shows the size)")
    g.add_argument("--normals", choices=("final", "vn"), default="final",
                   help="corner normals: the editor's 'final' (default) or the exporters' 'vn'")
    g.add_argument("--texture-dir", action="append", default=[], metavar="DIR", type=Path,
                   help="extra folder searched for textures after the model's own (repeatable)")
    _add_confinement_arguments(p)
    a = p.add_argument_group("animation")
    a.add_argument("--clips", metavar="SEL,...",
                   help="only these clips: ids (skeletal_0, frame_1), names, skeletal:NAME or frame:NAME")
    a.add_argument("--no-legacy-loop", dest="legacy_loop", action="store_false",
                   help="pre-1.7 files: do not loop clips (today's program) instead of looping them")
    a.add_argument("--vertex-anim", choices=("step", "linear", "none"), default="step",
                   help="glTF frame clips: stepped (default), interpolated or left out")
    a.add_argument("--morph-normals", action="store_true", help="glTF: also write NORMAL morph targets")
    a.add_argument("--split-clips", action="store_true",
                   help="also write one file per clip beside OUT (OUT.CLIP.ext), each with "
                   "the model and that clip alone")
    a.add_argument("--fps", type=float, default=30.0,
                   help="frame rate for resampling glTF/USD animations on import (default 30)")
    w = p.add_argument_group("glTF web delivery")
    w.add_argument("--quantize", action="store_true",
                   help="glTF: store vertex data as 16-bit integers (KHR_mesh_quantization)")
    w.add_argument("--compress", choices=("none", "draco", "meshopt"), default="none",
                   help="glTF: 'draco' compresses mesh geometry (KHR_draco_mesh_compression; "
                   "pip install 'mm3d2x[draco]'), 'meshopt' every vertex, index and animation "
                   "buffer losslessly (EXT_meshopt_compression; pip install 'mm3d2x[meshopt]'; "
                   "best with --quantize)")
    u = p.add_argument_group("USD")
    u.add_argument("--usd-clips", choices=("timeline", "variants", "per-prim"), default="timeline",
                   help="all clips end to end on one timeline (default), one variant per clip "
                   "(variant set 'clip' on the model prim), or the timeline with one "
                   "SkelAnimation per skeletal clip under the Skeleton (per-prim)")
    u.add_argument("--meters-per-unit", type=float, default=1.0, metavar="M",
                   help="alias of --units M (metres per model unit; not with --units)")
    u.add_argument("--no-usd-step-hold", dest="usd_step_hold", action="store_false",
                   help="do not add hold samples before stepped changes")
    u.add_argument("--no-usd-frame-normals", dest="usd_frame_normals", action="store_false",
                   help="leave frame-clip normals out (the mesh then holds none; consumers "
                   "compute them): a much smaller file for vertex-animated models")
    u.add_argument("--arkit", action="store_true", help="usdz: also follow ARKit's rules")


def conversion_kwargs(args: argparse.Namespace) -> dict[str, Any]:
    """The parsed conversion options as :class:`Options` keyword arguments (every
    option field the parser defines, under the same name)."""
    kwargs = {f.name: getattr(args, f.name) for f in fields(Options) if hasattr(args, f.name)}
    if hasattr(args, "max_frames"):
        kwargs["limits"] = Limits.from_kwargs(**{f.name: getattr(args, f.name)
                                                 for f in fields(Limits)})
    return kwargs


def _convert_parser() -> argparse.ArgumentParser:
    formats = ", ".join(sorted(BACKENDS))
    p = _Parser(
        prog="mm3d2x",
        usage="%(prog)s [options] IN OUT\n"
        "       %(prog)s info [--json] FILE\n"
        "       %(prog)s preview [options] MODEL OUT.png\n"
        "       %(prog)s batch [options] SRC... -o OUTDIR --to FMT,...",
        description=f"Convert 3D models between MM3D, glTF 2.0 and OpenUSD ({formats}). "
        "The input's format is recognised by its content, the output's follows OUT's "
        "extension. 'mm3d2x info FILE' describes a file instead, 'mm3d2x preview MODEL "
        "OUT.png' draws it (see 'mm3d2x info --help', 'mm3d2x preview --help').",
    )
    p.add_argument("--version", action="version", version=f"mm3d2x {__version__}")
    p.add_argument("input", metavar="IN", help="model to read (.mm3d, .glb, .gltf, .usd[acz])")
    p.add_argument("output", metavar="OUT", help="file to write; format by extension")
    add_conversion_options(p)
    o = p.add_argument_group("output")
    o.add_argument("--report", type=Path, metavar="FILE.json",
                   help="write the report (with every file written) as JSON")
    o.add_argument("--strict", action="store_true",
                   help="fail (exit 1) when the conversion gives a warning")
    o.add_argument("-q", "--quiet", action="store_true", help="print nothing but errors")
    o.add_argument("-v", "--verbose", action="store_true", help="also print informational notes")
    return p


def _info_parser() -> argparse.ArgumentParser:
    p = _Parser(prog="mm3d2x info", description="Describe a model file: sections, counts, "
                "joints, clips, materials and textures, warnings.")
    p.add_argument("file", metavar="FILE",
                   help="model file to describe (.mm3d, .glb, .gltf, .usd[acz]; recognised by "
                   "its content)")
    p.add_argument("--json", action="store_true",
                   help="print one JSON object (schema in README); on failure an object with "
                   "\"ok\": false and the error")
    p.add_argument("--texture-dir", action="append", default=[], metavar="DIR", type=Path,
                   help="extra folder searched for textures after the model's own (repeatable); "
                   "decides which textures count as found")
    p.add_argument("--no-legacy-loop", dest="legacy_loop", action="store_false",
                   help="pre-1.7 files: report clips as playing once (today's program) instead "
                   "of looping (the program that wrote them)")
    _add_confinement_arguments(p)
    return p


def _add_confinement_arguments(p: argparse.ArgumentParser) -> None:
    s = p.add_argument_group("untrusted input (see SECURITY.md)")
    s.add_argument("--asset-root", type=Path, metavar="DIR",
                   help="folder every file the model references must be in "
                   "(default: the model's own folder)")
    s.add_argument("--allow-outside", action="store_true",
                   help="open referenced files anywhere (trusted models only)")
    s.add_argument("--max-file-size", type=int, metavar="BYTES", default=DEFAULT_MAX_FILE_SIZE,
                   help=f"largest file read: the model, textures, buffers (default {DEFAULT_MAX_FILE_SIZE})")
    for f in dataclasses.fields(Limits):
        s.add_argument("--" + f.name.replace("_", "-"), type=int, metavar="N", default=None,
                       help=f"limit (default {f.default}; SECURITY.md)")


def _confinement_options(args: argparse.Namespace) -> dict[str, Any]:
    limits = Limits.from_kwargs(**{f.name: getattr(args, f.name)
                                   for f in dataclasses.fields(Limits)})
    return {"asset_root": args.asset_root, "allow_outside": args.allow_outside,
            "max_file_size": args.max_file_size, "limits": limits}


def _preview_parser() -> argparse.ArgumentParser:
    p = _Parser(prog="mm3d2x preview",
                description="Render a contact sheet of a model to a PNG: the rest pose, then "
                "K frames of each clip, textured, lit and labelled (needs the 'preview' "
                "extra: pip install 'mm3d2x[preview]').")
    p.add_argument("model", metavar="MODEL", help="model to show (.mm3d, .glb, .gltf, .usd[acz])")
    p.add_argument("output", metavar="OUT.png", help="PNG file to write")
    p.add_argument("--clips", metavar="SEL,...",
                   help="only these clips: ids (skeletal_0, frame_1), names, skeletal:NAME "
                   "or frame:NAME (default: every clip)")
    p.add_argument("--frames", type=int, default=4, metavar="K",
                   help="frames shown per clip, spread evenly, first and last included (default 4)")
    p.add_argument("--size", default="256x256", metavar="WxH",
                   help="size of each picture in pixels (default 256x256)")
    p.add_argument("--up-axis", choices=("auto", "y", "z"), default="auto",
                   help="the model's up axis, as for conversion: 'z' stands a Z-up model "
                   "(Cal3D, many MS3D) on +Y; 'auto' (default) follows the file")
    p.add_argument("--texture-dir", action="append", default=[], metavar="DIR", type=Path,
                   help="extra folder searched for textures after the model's own (repeatable)")
    p.add_argument("--no-legacy-loop", dest="legacy_loop", action="store_false",
                   help="pre-1.7 files: do not loop clips (today's program) instead of looping them")
    p.add_argument("-q", "--quiet", action="store_true", help="print nothing but errors")
    return p


def _run_preview(argv: Sequence[str]) -> int:
    args = _preview_parser().parse_args(argv)
    report = Report(file=args.model)
    try:
        if Path(args.output).suffix.lower() != ".png":
            raise UsageError("the preview is a PNG: OUT must end in .png", file=args.output)
        from .preview import parse_size, render_preview

        size = parse_size(args.size)
        try:
            scene, report = read(args.model, texture_dir=args.texture_dir)
        except OSError as exc:
            raise MM3DError(f"cannot read: {exc.strerror or exc}", file=args.model) from exc
        clips = [c for c in args.clips.split(",") if c] if args.clips else None
        try:
            render_preview(scene, args.output, clips=clips, frames=args.frames, size=size,
                           legacy_loop=args.legacy_loop, up_axis=args.up_axis)
        except OSError as exc:
            raise OutputError(f"cannot write: {exc.strerror or exc}", file=args.output) from exc
    except MM3DError as exc:
        _print_report(report, quiet=args.quiet, verbose=False)
        print(printable(f"mm3d2x: error: {exc}"), file=sys.stderr)
        return exc.exit_code
    _print_report(report, quiet=args.quiet, verbose=False)
    return EXIT_OK


def _print_report(report: Report, *, quiet: bool, verbose: bool) -> None:
    if quiet:
        return
    for entry in report:
        if entry.severity == "info" and not verbose:
            continue
        print(printable(str(entry)), file=sys.stderr)


def error_object(error: MM3DError) -> dict[str, object]:
    """The JSON form of an error (``--report``, ``info --json``)."""
    return {
        "code": error.code,
        "type": type(error).__name__,
        "message": str(error),
        "file": error.file,
        "section": error.section,
        "offset": error.offset,
        "exit_code": error.exit_code,
    }


def _write_report(path: Path, report: Report, error: MM3DError | None,
                  written: Sequence[Path] = ()) -> None:
    doc = report.to_dict()
    doc["ok"] = error is None
    doc["files_written"] = [str(p) for p in written]
    if error is not None:
        doc["error"] = error_object(error)
    with staged_output(path) as stage:
        stage.write_bytes(path.name, (json.dumps(doc, indent=2, ensure_ascii=False) + "\n").encode())


def _run_info(argv: Sequence[str]) -> int:
    args = _info_parser().parse_args(argv)
    from .info import INFO_SCHEMA, describe, format_text

    try:
        try:
            scene, report = read(args.file, texture_dir=args.texture_dir,
                                 **_confinement_options(args))
        except OSError as exc:
            raise InputError(f"cannot read: {exc.strerror or exc}", file=args.file) from exc
        doc = describe(scene, report, legacy_loop=args.legacy_loop)
    except MM3DError as exc:
        if args.json:
            failed = {"schema": INFO_SCHEMA, "ok": False, "file": args.file,
                      "error": error_object(exc)}
            print(json_printable(json.dumps(failed, indent=2, ensure_ascii=False)))
        print(printable(f"mm3d2x: error: {exc}"), file=sys.stderr)
        return exc.exit_code
    if args.json:
        print(json_printable(json.dumps({**doc, "ok": True}, indent=2, ensure_ascii=False)))
    else:
        print(printable(format_text(doc), keep_newlines=True))
    return EXIT_OK


def _run_convert(argv: Sequence[str]) -> int:
    args = _convert_parser().parse_args(argv)
    report = Report(file=args.input)
    error: MM3DError | None = None
    report_allowed = True  # False when the report itself would replace an input
    written: list[Path] = []
    try:
        options = Options.from_kwargs(**conversion_kwargs(args))
        backend_for(args.output, role="output")
        try:
            check_outputs([Path(args.output)], [Path(args.input)], report=args.report)
        except UsageError:
            report_allowed = False
            raise
        with recording_writes() as written:
            convert_into(args.input, args.output, options=options, report=report,
                         report_path=args.report)
        if args.strict:
            from .codes import NOT_STRICT  # the code registry: only --strict reads it

            counted = [e for e in report.warnings if e.code not in NOT_STRICT]
            if counted:
                raise StrictError(f"{len(counted)} warning(s) under --strict", file=args.input)
    except MM3DError as exc:
        error = exc
        if isinstance(exc, ClobberError) and args.report is not None and \
                exc.output == Path(args.report):
            report_allowed = False  # writing it would replace an input
    _print_report(report, quiet=args.quiet, verbose=args.verbose)
    if args.report is not None and report_allowed:
        try:
            _write_report(args.report, report, error, written)
        except MM3DError as exc:
            print(printable(f"mm3d2x: error: {exc}"), file=sys.stderr)
            return exc.exit_code
    if error is not None:
        print(printable(f"mm3d2x: error: {error}"), file=sys.stderr)
        return error.exit_code
    return EXIT_OK


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``mm3d2x`` command; returns the exit code."""
    args = list(sys.argv[1:] if argv is None else argv)
    try:
        if args and args[0] == "info":
            return _run_info(args[1:])
        if args and args[0] == "preview":
            return _run_preview(args[1:])
        if args and args[0] == "batch":
            from .batch.cli import run_batch

            return run_batch(args[1:])
        if args and args[0] == "convert":
            args = args[1:]
        return _run_convert(args)
    except SystemExit as exc:  # argparse's --help / --version / usage errors
        return int(exc.code) if isinstance(exc.code, int) else EXIT_USAGE
    except KeyboardInterrupt:
        return 130
    except BrokenPipeError:  # `mm3d2x info … | head -1`: the reader left; stop quietly
        _silence_stdout()
        return EXIT_INPUT


def run() -> int:
    """The ``mm3d2x`` process (console script, ``python -m mm3d2x``): :func:`main` with
    the collector told that what exists before and after it (numpy, the package, the
    backends it loaded) lives until exit, so neither the collections during the run nor
    the full one at interpreter shutdown walk those objects again (≈ 10 % of a run)."""
    gc.freeze()
    code = main()
    gc.freeze()
    return code


def _silence_stdout() -> None:
    """Point stdout at /dev/null so the interpreter's final flush cannot fail again."""
    import os

    try:
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        os.close(devnull)
    except (OSError, ValueError):
        pass


if __name__ == "__main__":
    sys.exit(run())
