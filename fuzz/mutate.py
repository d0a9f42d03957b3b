"""Mutations of seed files for fuzzing the readers: byte-level for every format, and
structure-aware ones for glTF JSON and usda text. Deterministic for a given
``random.Random``, so a CI run with a fixed seed repeats exactly."""

from __future__ import annotations

import json
import random
import re
import struct
from typing import Any

INTERESTING_INTS = [0, 1, -1, 2, 3, 4, 7, 8, 255, 256, 65535, 65536, 2**31 - 1, -2**31,
                    2**32 - 1, 2**53, -2**63, 10**12]
INTERESTING_FLOATS = [0.0, -0.0, 1e308, -1e308, 1e-310, 1e5, 1e9, 3.4e38, float("nan"),
                      float("inf"), -float("inf")]


def mutate_bytes(rng: random.Random, data: bytes) -> bytes:
    """One to four random byte-level edits (bit flips, magic values, cuts, splices)."""
    out = bytearray(data)
    for _ in range(rng.randint(1, 4)):
        if not out:
            out += bytes(rng.randrange(256) for _ in range(8))
        op = rng.randrange(7)
        pos = rng.randrange(len(out))
        if op == 0:
            out[pos] ^= 1 << rng.randrange(8)
        elif op == 1:
            out[pos] = rng.choice([0, 0xFF, 0x7F, 0x80, 0x01])
        elif op == 2:  # a 32-bit little-endian extreme
            value = rng.choice(INTERESTING_INTS) & 0xFFFFFFFF
            out[pos:pos + 4] = struct.pack("<I", value)
        elif op == 3:
            del out[pos:pos + rng.randint(1, 64)]
        elif op == 4:
            out[pos:pos] = bytes(rng.randrange(256) for _ in range(rng.randint(1, 16)))
        elif op == 5:
            end = min(len(out), pos + rng.randint(1, 256))
            out[pos:pos] = out[pos:end]
        else:
            del out[pos:]
    return bytes(out)


def _paths(node: Any, prefix: tuple = ()) -> list[tuple]:
    found = [prefix]
    if isinstance(node, dict):
        for key, value in node.items():
            if key != "uri" or not str(value).startswith("data:"):
                found += _paths(value, prefix + (key,))
    elif isinstance(node, list):
        for i, value in enumerate(node[:64]):
            found += _paths(value, prefix + (i,))
    return found


def _replacement(rng: random.Random, old: Any) -> Any:
    choices: list[Any] = [rng.choice(INTERESTING_INTS), rng.choice(INTERESTING_FLOATS),
                          "x", "", [], {}, None, True, [old, old], -1]
    if isinstance(old, str):
        choices += ["../" * 8 + "etc/passwd", "/dev/zero", "%2E%2E%2Fsecret", "a" * 300,
                    "\x1b[31m"]
    if isinstance(old, list) and old:
        choices += [old[:-1], old * 3, old[::-1]]
    return rng.choice(choices)


def mutate_gltf_json(rng: random.Random, tree: dict[str, Any]) -> bytes:
    """A glTF JSON tree with one to three values replaced (or deeply nested), as text."""
    tree = json.loads(json.dumps(tree))
    for _ in range(rng.randint(1, 3)):
        paths = [p for p in _paths(tree) if p]
        if not paths:
            break
        path = rng.choice(paths)
        parent: Any = tree
        for key in path[:-1]:
            parent = parent[key]
        if rng.random() < 0.02:
            parent[path[-1]] = _DEEP
        else:
            parent[path[-1]] = _replacement(rng, parent[path[-1]])
    text = json.dumps(tree, allow_nan=True)
    return text.replace(json.dumps(_DEEP), "[" * 100_000 + "]" * 100_000).encode()


#: Stands for 100,000 nested arrays (too deep for Python's own json to build).
_DEEP = "\u0000deep\u0000"


_NUMBER = re.compile(rb"-?\d+(?:\.\d+)?(?:e[-+]?\d+)?")


def mutate_usda(rng: random.Random, data: bytes) -> bytes:
    """usda text with numbers replaced by extremes, lines dropped or repeated."""
    lines = data.split(b"\n")
    for _ in range(rng.randint(1, 4)):
        i = rng.randrange(len(lines))
        op = rng.randrange(4)
        if op == 0:
            numbers = list(_NUMBER.finditer(lines[i]))
            if numbers:
                m = rng.choice(numbers)
                value = str(rng.choice(INTERESTING_INTS + INTERESTING_FLOATS)).encode()
                lines[i] = lines[i][:m.start()] + value + lines[i][m.end():]
        elif op == 1:
            del lines[i]
        elif op == 2:
            lines.insert(i, lines[i])
        else:
            lines[i] = mutate_bytes(rng, lines[i])
        if not lines:
            lines = [b"#usda 1.0"]
    return b"\n".join(lines)
