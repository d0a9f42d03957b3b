"""Assimp side of the side-by-side figures: finds (or, as root, installs) Debian's
``assimp`` command, and makes MS3D copies of models with the real program."""

from __future__ import annotations

import os
import shutil
import subprocess
from pathlib import Path

#: Debian package holding the ``assimp`` command line tool.
ASSIMP_PACKAGE = "assimp-utils"


def ensure_assimp() -> tuple[str | None, str]:
    """(path of ``assimp`` or None, a note saying how it was found or why it is missing).
    As root, a missing tool is installed with apt-get."""
    exe = shutil.which("assimp")
    if exe:
        return exe, f"assimp found at {exe}"
    if os.geteuid() != 0 or shutil.which("apt-get") is None:
        return None, (f"assimp missing and not installable here (needs root and apt-get: "
                      f"apt-get install {ASSIMP_PACKAGE}); Assimp figures skipped")
    env = dict(os.environ, DEBIAN_FRONTEND="noninteractive")
    for cmd in (["apt-get", "update", "-q"], ["apt-get", "install", "-y", "-q", ASSIMP_PACKAGE]):
        done = subprocess.run(cmd, env=env, capture_output=True, text=True)
        if done.returncode != 0:
            return None, f"installing {ASSIMP_PACKAGE} failed: {done.stderr.strip()[-300:]}"
    exe = shutil.which("assimp")
    if exe:
        return exe, f"assimp installed now (apt-get install {ASSIMP_PACKAGE})"
    return None, f"{ASSIMP_PACKAGE} installed but no assimp command found"


def make_ms3d(mm3d: Path, folder: Path) -> Path | None:
    """MS3D copy of ``mm3d`` written by the real program, in ``folder`` (the model and
    the files beside it are copied there first, so the source stays untouched)."""
    program = shutil.which("mm3d")
    if program is None:
        return None
    work = folder / mm3d.stem
    if mm3d.parent.name and (mm3d.parent / "MANIFEST.md").is_file():
        shutil.copytree(mm3d.parent, work, dirs_exist_ok=True)
    else:
        work.mkdir(parents=True, exist_ok=True)
        shutil.copy2(mm3d, work / mm3d.name)
    for path in [work, *work.rglob("*")]:
        path.chmod(path.stat().st_mode | 0o200)
    copy = work / mm3d.name
    env = dict(os.environ, QT_QPA_PLATFORM="offscreen")
    subprocess.run([program, "--convert", "ms3d", str(copy)], cwd=work, env=env,
                   capture_output=True, timeout=300)
    out = copy.with_suffix(".ms3d")
    return out if out.is_file() and out.stat().st_size > 0 else None


def assimp_export_command(exe: str, ms3d: Path, out: Path) -> list[str]:
    """``assimp export X.ms3d X.glb``."""
    return [exe, "export", str(ms3d), str(out)]
