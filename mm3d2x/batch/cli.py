"""``mm3d2x batch SRC… -o OUTDIR --to glb,usdc [options]``.

Exit codes: 0 every input converted or up to date, 1 an input failed (or, with
``--strict``, gave a warning; or the batch was stopped), 2 usage, 3 output not writable.
"""

from __future__ import annotations

import argparse
import re
import sys
from collections.abc import Sequence
from pathlib import Path

from ..report import MM3DError
from .results import EXIT_USAGE

_SIZE = re.compile(r"^\s*(\d+(?:\.\d+)?)\s*([kmgt]?)i?b?\s*$", re.IGNORECASE)
_UNITS = {"": 1, "k": 1 << 10, "m": 1 << 20, "g": 1 << 30, "t": 1 << 40}


def parse_size(text: str) -> int:
    """``512M``, ``2G``, ``1.5GiB`` or plain bytes → bytes."""
    match = _SIZE.match(text)
    if match is None or float(match.group(1)) <= 0:
        raise argparse.ArgumentTypeError(f"not a size: {text!r} (examples: 512M, 2G)")
    return int(float(match.group(1)) * _UNITS[match.group(2).lower()])


def _positive(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        value = -1
    if not value > 0:
        raise argparse.ArgumentTypeError(f"not a positive number: {text!r}")
    return value


def batch_parser() -> argparse.ArgumentParser:
    from ..cli import _Parser, add_conversion_options

    p = _Parser(prog="mm3d2x batch", description=(
        "Convert many models: SRC are files, folders (searched recursively for "
        ".mm3d, .glb, .gltf and .usd[acz]) or glob patterns; outputs mirror the source "
        "tree under OUTDIR, once per format. Inputs whose outputs are up to date are "
        "skipped; one bad file never stops the batch."))
    p.add_argument("sources", nargs="+", metavar="SRC",
                   help="model files, folders (recursive) or glob patterns ('**' works)")
    p.add_argument("-o", "--out-dir", required=True, type=Path, metavar="OUTDIR",
                   help="where outputs go (created; holds the manifest of what is up to date)")
    p.add_argument("--to", required=True, metavar="FMT,...",
                   help="output formats: glb, gltf, usda, usdc, usdz, mm3d (comma-separated)")
    r = p.add_argument_group("running")
    r.add_argument("-j", "--jobs", type=int, default=None, metavar="N",
                   help="worker processes (default: the CPU count)")
    r.add_argument("--timeout", type=_positive, metavar="SECONDS",
                   help="time limit per file (its worker is replaced when exceeded)")
    r.add_argument("--max-memory", type=parse_size, metavar="SIZE",
                   help="memory cap per file, e.g. 2G (its worker is replaced when exceeded)")
    r.add_argument("--force", action="store_true", help="convert even what is up to date")
    r.add_argument("--fail-fast", action="store_true", help="stop at the first failed input")
    r.add_argument("--executor", choices=("processes", "inline", "dask"), default=None,
                   help="worker processes (default), this process, or a Dask cluster")
    r.add_argument("--scheduler", metavar="tcp://HOST:PORT",
                   help="address of the Dask scheduler (with --executor dask)")
    r.add_argument("--ship", action="store_true",
                   help="Dask workers do not see these files: send inputs, receive outputs")
    add_conversion_options(p)
    o = p.add_argument_group("output")
    o.add_argument("--report", type=Path, metavar="FILE.json",
                   help="write the batch report (status, files, warnings per input) as JSON")
    o.add_argument("--strict", action="store_true",
                   help="count an input with warnings as failed (exit 1)")
    o.add_argument("-q", "--quiet", action="store_true",
                   help="no progress bar or summary: only failures, one per line")
    return p


def run_batch(argv: Sequence[str]) -> int:
    """Run ``mm3d2x batch``; returns the exit code."""
    from ..cli import conversion_kwargs
    from .engine import BatchInterrupted, convert_many
    from .progress import for_terminal

    args = batch_parser().parse_args(argv)
    if args.executor == "dask" and not args.scheduler:
        print("mm3d2x batch: error: --executor dask needs --scheduler tcp://HOST:PORT",
              file=sys.stderr)
        return EXIT_USAGE
    if args.report is not None and args.report.suffix.lower() != ".json":
        print("mm3d2x batch: error: --report needs a .json file name", file=sys.stderr)
        return EXIT_USAGE
    interrupted = False
    try:
        report = convert_many(
            args.sources, args.out_dir, args.to, jobs=args.jobs, executor=args.executor,
            scheduler=args.scheduler, ship=args.ship, progress=for_terminal(quiet=args.quiet),
            force=args.force, fail_fast=args.fail_fast, strict=args.strict,
            timeout=args.timeout, max_memory=args.max_memory, **conversion_kwargs(args))
    except BatchInterrupted as stop:
        report, interrupted = stop.report, True
    except MM3DError as exc:
        print(f"mm3d2x batch: error: {exc}", file=sys.stderr)
        return exc.exit_code
    if args.report is not None:
        try:
            report.write_json(args.report)
        except MM3DError as exc:
            print(f"mm3d2x batch: error: {exc}", file=sys.stderr)
            return exc.exit_code
    if report.output_error:
        print(f"mm3d2x batch: error: {report.output_error}", file=sys.stderr)
    return 130 if interrupted else report.exit_code
