"""Coverage-guided fuzzing of one reader with atheris (libFuzzer), seeded from the same
corpus as the CI campaign. In-process: for the MM3D and glTF readers (pure Python and
numpy); USD's native parser is covered by fuzz/campaign.py, whose child survives it.

    python fuzz/atheris_readers.py mm3d -max_total_time=600
    python fuzz/atheris_readers.py gltf -runs=100000

An uncaught exception other than MM3DError is a finding: libFuzzer stops and writes
the input as crash-* in the current folder.
"""

from __future__ import annotations

import sys
import tempfile
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path[:0] = [str(HERE.parent), str(HERE.parent / "tests"), str(HERE)]

import atheris  # noqa: E402

with atheris.instrument_imports():
    import mm3d2x  # noqa: F401
    from mm3d2x.api import read

from mm3d2x.report import MM3DError  # noqa: E402

FORMAT_OF = {"mm3d": ".mm3d", "glb": ".glb", "gltf": ".gltf"}


def main() -> None:
    target = sys.argv[1] if len(sys.argv) > 1 else "mm3d"
    fmt = FORMAT_OF[target]

    def one_input(data: bytes) -> None:
        try:
            read(data, format=fmt)
        except MM3DError:
            pass

    from campaign import seed_corpus

    corpus = Path(tempfile.mkdtemp(prefix=f"mm3d2x-fuzz-{target}-"))
    for i, (_name, data) in enumerate(seed_corpus()[fmt]):
        (corpus / f"seed{i}").write_bytes(data)
    atheris.Setup([sys.argv[0], str(corpus), *sys.argv[2:]], one_input)
    atheris.Fuzz()


if __name__ == "__main__":
    main()
