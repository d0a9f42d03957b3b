"""Printed text is safe on a terminal, a closed pipe is a quiet exit, long names from
a model do not make the output unwritable, library warnings become report entries."""

from __future__ import annotations

import json
import subprocess
import sys
import warnings
from pathlib import Path

import pytest
from hostile import deep_chain_mm3d, glb, minimal_gltf, triangle_scene

import mm3d2x
from mm3d2x.cli import main
from mm3d2x.convert.pipeline import library_warnings
from mm3d2x.mm3d.write.writer import encode_mm3d
from mm3d2x.report import Report
from mm3d2x.terminal import json_printable, printable

EVIL = "bone\x1b]0;owned\x07\x9b31m\u202eend"


def evil_model(tmp_path: Path) -> Path:
    scene = triangle_scene(2)
    scene.joints[0].name = EVIL
    scene.name = EVIL
    path = tmp_path / "evil.mm3d"
    path.write_bytes(encode_mm3d(scene))
    return path


@pytest.mark.parametrize("as_json", [False, True])
def test_control_characters_never_reach_the_terminal(
        as_json: bool, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    path = evil_model(tmp_path)
    code = main(["info", str(path)] + (["--json"] if as_json else []))
    out = capsys.readouterr().out
    assert code == 0
    for bad in ("\x1b", "\x07", "\x9b", "\u202e"):
        assert bad not in out
    if as_json:  # the same value, escaped
        names = [j["name"] for j in json.loads(out)["joints"]]
        assert names[0] == EVIL


def test_printable_escapes_and_keeps_text() -> None:
    assert printable("a\x1b[2Jb") == "a\\x1b[2Jb"
    assert printable("line\nnext", keep_newlines=True) == "line\nnext"
    assert printable("line\nnext") == "line\\x0anext"
    assert printable("héllo wörld ✓") == "héllo wörld ✓"
    text = json.dumps({"k": "x\x9by\u202e"}, ensure_ascii=False)
    assert json.loads(json_printable(text)) == {"k": "x\x9by\u202e"}


def test_errors_with_control_characters_are_escaped(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    bad = tmp_path / "x\x1b[31m.mm3d"
    bad.write_bytes(b"MISFIT3D" + bytes(8))
    code = main([str(bad), str(tmp_path / "o.glb")])
    err = capsys.readouterr().err
    assert code == 1 and "\x1b" not in err and "\\x1b" in err


def test_a_closed_pipe_is_a_quiet_exit(tmp_path: Path) -> None:
    path = tmp_path / "chain.mm3d"
    path.write_bytes(deep_chain_mm3d(900))  # a long JSON document
    proc = subprocess.Popen([sys.executable, "-m", "mm3d2x", "info", "--json", str(path)],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    assert proc.stdout is not None and proc.stderr is not None
    proc.stdout.read(10)
    proc.stdout.close()  # like `| head -c 10`
    err = proc.stderr.read().decode()
    proc.wait(60)
    assert "Traceback" not in err and "BrokenPipe" not in err, err


def test_a_long_image_name_still_writes(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    import base64
    import io

    from PIL import Image

    png = io.BytesIO()
    Image.new("RGB", (2, 2), (1, 2, 3)).save(png, format="PNG")
    tree = minimal_gltf()
    tree["images"] = [{"name": "n" * 400, "uri": "data:image/png;base64,"
                       + base64.b64encode(png.getvalue()).decode()}]
    tree["textures"] = [{"source": 0}]
    tree["materials"] = [{"pbrMetallicRoughness": {"baseColorTexture": {"index": 0}}}]
    tree["meshes"][0]["primitives"][0]["material"] = 0
    (tmp_path / "long.glb").write_bytes(glb(tree))
    for out in ("long.gltf", "long.mm3d"):
        code = main([str(tmp_path / "long.glb"), str(tmp_path / out)])
        assert code == 0, capsys.readouterr().err
    written = [p for p in (tmp_path / "long_textures").iterdir()]
    assert written and all(len(p.name.encode()) <= 255 for p in written)


def test_library_warnings_become_report_entries() -> None:
    report = Report()
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # a raw warning would fail the test
        with library_warnings(report):
            warnings.warn("overflow encountered", RuntimeWarning, stacklevel=1)
            warnings.warn("overflow encountered", RuntimeWarning, stacklevel=1)
    assert [e.code for e in report] == ["library-warning"]
    assert "RuntimeWarning: overflow encountered" in report.entries[0].message


def test_a_read_reports_library_warnings(monkeypatch: pytest.MonkeyPatch) -> None:
    import mm3d2x.mm3d as backend

    real = backend.read_scene

    def noisy(*args, **kwargs):  # type: ignore[no-untyped-def]
        warnings.warn("a library's complaint", UserWarning, stacklevel=1)
        return real(*args, **kwargs)

    monkeypatch.setattr(backend, "read_scene", noisy)
    _, report = mm3d2x.read(encode_mm3d(triangle_scene(1)))
    assert report.has("library-warning")
