"""usdz packages: the layer is written as a .usdc with its textures into a private
folder, packaged with UsdUtils (ARKit's variant when ``options.arkit``), and the package
moved into place atomically. Textures are PNG or JPEG already (others were re-encoded).
"""

from __future__ import annotations

import tempfile
from pathlib import Path

from pxr import Sdf, Tf, UsdUtils

from ...atomic import staged_output
from ...options import WriteOptions
from ...report import OutputError, Report
from ...scene import Scene
from .names import prim_name


def write_usdz(scene: Scene, path: Path, *, options: WriteOptions, report: Report) -> None:
    """Write ``scene`` as a usdz package at ``path`` (all or nothing)."""
    from .writer import write_layer

    path = Path(path)
    with tempfile.TemporaryDirectory(prefix="mm3d2x-usdz-") as work:
        try:
            layer = write_layer(scene, Path(work), prim_name(path.stem or "model") + ".usdc",
                                options=options, report=report, asset_identifier=path.name)
            with staged_output(path) as staging:
                out = staging.file(path.name)
                package = (UsdUtils.CreateNewARKitUsdzPackage if options.arkit
                           else UsdUtils.CreateNewUsdzPackage)
                if not package(Sdf.AssetPath(str(layer)), str(out)) or not out.is_file():
                    raise OutputError("packaging the usdz failed", file=str(path))
        except Tf.ErrorException as exc:
            raise OutputError(f"USD error: {str(exc).strip().splitlines()[-1]}", file=str(path)) from exc
