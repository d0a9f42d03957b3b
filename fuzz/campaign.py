"""Fuzzing campaigns over every reader: seed corpora from the shared samples (and a few
inputs built here), mutated deterministically, each case read in a child process with
a time limit and a memory cap so that a hang, a crash or a blow-up is counted instead of
stopping the run.

    python fuzz/campaign.py --seed 1 --cases 200          # what CI runs (fixed)
    python fuzz/campaign.py --seed $RANDOM --cases 5000   # a longer random campaign

Findings (tracebacks, signals, hangs, memory exhaustion) are written to
``fuzz/findings/FORMAT-N.bin`` so each can become a regression test.
"""

from __future__ import annotations

import argparse
import json
import random
import sys
import tempfile
import time
from collections import Counter
from collections.abc import Callable
from pathlib import Path

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
sys.path[:0] = [str(ROOT), str(ROOT / "tests"), str(HERE)]

from mutate import mutate_bytes, mutate_gltf_json, mutate_usda  # noqa: E402

from mm3d2x.isolation import (  # noqa: E402
    ChildFailedError,
    ChildMemoryError,
    ChildRunner,
    ChildTimeoutError,
)
from mm3d2x.report import MM3DError  # noqa: E402

SHARED = ROOT.parent / "shared"
FORMATS = (".mm3d", ".glb", ".gltf", ".usda", ".usdc", ".usdz")
#: How the USD reader words a failure of its child process.
_USD_CHILD = "the USD reader failed on this file"
#: Outcomes that are findings (anything but a result or a clean MM3DError).
FINDINGS = ("traceback", "signal", "hang", "memory")


def seed_corpus() -> dict[str, list[tuple[str, bytes]]]:
    """Seed files per input format: the shared samples, foreign samples, and our own
    outputs of one sample in every format."""
    from hostile import glb, minimal_gltf, with_animation

    import mm3d2x

    corpus: dict[str, list[tuple[str, bytes]]] = {f: [] for f in FORMATS}
    for folder in ("samples", "samples-mm3d2020"):
        for path in sorted((SHARED / folder).glob("*/*.mm3d")):
            corpus[".mm3d"].append((f"{folder}/{path.name}", path.read_bytes()))
    foreign = SHARED / "foreign-samples"
    for name in ("RiggedSimple.glb", "RiggedFigure.glb", "Fox.glb"):
        corpus[".glb"].append((name, (foreign / name).read_bytes()))
    corpus[".gltf"].append(("SimpleSkin.gltf", (foreign / "SimpleSkin.gltf").read_bytes()))
    corpus[".usda"].append(("handmade_skinned_quad.usda",
                            (foreign / "handmade_skinned_quad.usda").read_bytes()))
    corpus[".usdz"].append(("RiggedSimple_usdwg.usdz",
                            (foreign / "RiggedSimple_usdwg.usdz").read_bytes()))
    animated = with_animation(minimal_gltf(), 2.0)
    corpus[".glb"].append(("minimal.glb", glb(animated)))
    corpus[".gltf"].append(("minimal.gltf", json.dumps(animated).encode()))
    bird = SHARED / "samples" / "ms3d_bird" / "Bird.mm3d"
    with tempfile.TemporaryDirectory() as work:
        for suffix in (".glb", ".usda", ".usdc", ".usdz"):
            out = Path(work) / ("bird" + suffix)
            mm3d2x.convert(bird, out)
            corpus[suffix].append(("bird" + suffix, out.read_bytes()))
    return corpus


def _mutator(fmt: str, seed_data: bytes) -> Callable[[random.Random], bytes]:
    if fmt == ".gltf":
        tree = json.loads(seed_data)
        return lambda rng: (mutate_gltf_json(rng, tree) if rng.random() < 0.8
                            else mutate_bytes(rng, seed_data))
    if fmt == ".usda":
        return lambda rng: (mutate_usda(rng, seed_data) if rng.random() < 0.7
                            else mutate_bytes(rng, seed_data))
    return lambda rng: mutate_bytes(rng, seed_data)


def run_case(runner: ChildRunner, fmt: str, data: bytes, time_limit: float) -> str:
    """``ok``, ``error`` (a clean MM3DError), ``contained`` (the USD reader's own child
    died and the read failed cleanly, as a user sees it) or a finding (see
    :data:`FINDINGS`). Reads go through the API as a user's would (USD in its child)."""
    try:
        runner.call("mm3d2x.api:read", data, format=fmt, time_limit=time_limit)
    except ChildFailedError as exc:
        if _USD_CHILD in str(exc):  # the USD reader's own child died; the read failed cleanly
            return "contained"
        if isinstance(exc, ChildTimeoutError):
            return "hang"
        if isinstance(exc, ChildMemoryError):
            return "memory"
        return "signal"
    except MM3DError:
        return "error"
    except Exception:  # noqa: BLE001 - an uncaught exception in a reader is the finding
        return "traceback"
    return "ok"


def campaign(seed: int, cases: int, *, time_limit: float = 20.0,
             memory_limit: int = 3 << 30, findings_dir: Path | None = None,
             formats: tuple[str, ...] = FORMATS) -> dict[str, Counter[str]]:
    """``cases`` mutations per format from the seed corpus, deterministic for ``seed``."""
    corpus = seed_corpus()
    results: dict[str, Counter[str]] = {}
    with ChildRunner(memory_limit=memory_limit) as runner:
        for fmt in formats:
            rng = random.Random(f"{seed}:{fmt}")
            mutators = [(name, _mutator(fmt, data)) for name, data in corpus[fmt]]
            counts: Counter[str] = Counter()
            for i in range(cases):
                _name, mutate = mutators[i % len(mutators)]
                data = mutate(rng)
                outcome = run_case(runner, fmt, data, time_limit)
                counts[outcome] += 1
                if outcome in FINDINGS and findings_dir is not None:
                    findings_dir.mkdir(parents=True, exist_ok=True)
                    (findings_dir / f"{fmt[1:]}-{seed}-{i}-{outcome}.bin").write_bytes(data)
            results[fmt] = counts
    return results


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument("--cases", type=int, default=200, help="cases per format")
    parser.add_argument("--formats", default=",".join(FORMATS))
    args = parser.parse_args()
    started = time.perf_counter()
    results = campaign(args.seed, args.cases, findings_dir=HERE / "findings",
                       formats=tuple(args.formats.split(",")))
    bad = 0
    for fmt, counts in results.items():
        print(f"{fmt:6} " + "  ".join(f"{k}={counts[k]}"
                                      for k in ("ok", "error", "contained") + FINDINGS))
        bad += sum(counts[k] for k in FINDINGS)
    print(f"seed {args.seed}: {bad} findings in {time.perf_counter() - started:.0f} s")
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
