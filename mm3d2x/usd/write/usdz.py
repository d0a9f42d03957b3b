"""usdz packages: the layer is written as a .usdc with its textures into a private
folder, packaged with UsdUtils (ARKit's variant when ``options.arkit``), and the package
moved into place atomically. Textures are PNG or JPEG already (others were re-encoded).
Entry timestamps are fixed (``SOURCE_DATE_EPOCH`` when set, else 1980-01-01), so the
same scene gives the same bytes on every run.
"""

from __future__ import annotations

import os
import time
import zipfile
from pathlib import Path

from pxr import Sdf, Tf, UsdUtils

from ...atomic import staged_output
from ...options import WriteOptions
from ...report import OutputError, Report
from ...scene import Scene
from .evaluated import LayerValues
from .names import prim_name


def write_usdz(scene: Scene, path: Path, *, options: WriteOptions, report: Report,
               values: LayerValues | None = None) -> None:
    """Write ``scene`` as a usdz package at ``path`` (all or nothing); ``values`` as
    for :func:`~.writer.write_layer`."""
    from .writer import write_layer

    path = Path(path)
    # The layer and textures are staged beside the output too (not in $TMPDIR): a killed
    # run leaves nothing elsewhere, and the next run removes what it left here.
    with staged_output(path) as staging:
        try:
            layer = write_layer(scene, staging.scratch, prim_name(path.stem or "model") + ".usdc",
                                options=options, report=report, asset_identifier=path.name,
                                values=values)
            out = staging.file(path.name)
            package = (UsdUtils.CreateNewARKitUsdzPackage if options.arkit
                       else UsdUtils.CreateNewUsdzPackage)
            if not package(Sdf.AssetPath(str(layer)), str(out)) or not out.is_file():
                raise OutputError("packaging the usdz failed", file=str(path))
            fix_zip_timestamps(out)
        except Tf.ErrorException as exc:
            raise OutputError(f"USD error: {str(exc).strip().splitlines()[-1]}", file=str(path)) from exc


def _dos_timestamp() -> tuple[int, int]:
    """(time, date) in the zip format for SOURCE_DATE_EPOCH, else 1980-01-01 00:00."""
    try:
        epoch = int(os.environ.get("SOURCE_DATE_EPOCH", ""))
    except ValueError:
        epoch = 0
    t = time.gmtime(max(epoch, 315532800))  # the zip format starts in 1980
    year = min(t.tm_year, 2107)
    return ((t.tm_hour << 11) | (t.tm_min << 5) | (t.tm_sec // 2),
            ((year - 1980) << 9) | (t.tm_mon << 5) | t.tm_mday)


def fix_zip_timestamps(path: Path) -> None:
    """Overwrite every entry's modification time in place (local headers and central
    directory), leaving sizes and the 64-byte data alignment untouched."""
    stamp = _dos_timestamp()
    packed = stamp[0].to_bytes(2, "little") + stamp[1].to_bytes(2, "little")
    with zipfile.ZipFile(path) as zf:
        local = [info.header_offset for info in zf.infolist()]
        central = zf.start_dir
        count = len(local)
    with open(path, "r+b") as f:
        for offset in local:
            f.seek(offset)
            if f.read(4) != b"PK\x03\x04":
                raise OutputError("unexpected usdz layout", file=str(path))
            f.seek(offset + 10)
            f.write(packed)
        position = central
        for _ in range(count):
            f.seek(position)
            header = f.read(46)
            if header[:4] != b"PK\x01\x02":
                raise OutputError("unexpected usdz layout", file=str(path))
            f.seek(position + 12)
            f.write(packed)
            sizes = [int.from_bytes(header[i:i + 2], "little") for i in (28, 30, 32)]
            position += 46 + sum(sizes)
