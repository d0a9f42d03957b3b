"""The USD writer computes its large arrays (corner normals, skin influences, the
extents hint) before the USD library is loaded, so their temporaries never add to
pxr's own memory; choosing the USD backend alone does not load it either, and only a
.usdz loads the packager (UsdUtils)."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

from conftest import shared_sample

_PROBE = """
import json, sys
import mm3d2x
from mm3d2x.usd.write import evaluated
seen = {}
def recording(name, fn):
    def run(*args, **kwargs):
        seen[name] = "pxr" in sys.modules
        return fn(*args, **kwargs)
    return run
for name in ("corner_normals32", "skin_influences", "extents_hint"):
    setattr(evaluated, name, recording(name, getattr(evaluated, name)))
from mm3d2x.convert import backend_for
backend_for(sys.argv[2], role="output")
seen["backend chosen"] = "pxr" in sys.modules
mm3d2x.convert(sys.argv[1], sys.argv[2])
seen["written"] = "pxr" in sys.modules
seen["packager loaded"] = "pxr.UsdUtils" in sys.modules
print(json.dumps(seen))
"""


def test_large_arrays_are_evaluated_before_pxr_loads(tmp_path: Path) -> None:
    out = tmp_path / "bird.usdc"
    done = subprocess.run([sys.executable, "-c", _PROBE, str(shared_sample("ms3d_bird")),
                           str(out)], capture_output=True, text=True, check=True)
    assert out.is_file()
    seen = json.loads(done.stdout.strip().splitlines()[-1])
    assert seen == {"backend chosen": False, "skin_influences": False,
                    "corner_normals32": False, "extents_hint": False, "written": True,
                    "packager loaded": False}
