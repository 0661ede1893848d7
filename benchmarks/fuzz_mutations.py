"""The mutations of the fuzzing harness (benchmarks/fuzz.py): each takes a file's bytes and a seeded
``random.Random`` and returns mutated bytes (text: truncation, bit flips, random bytes, deleted / duplicated /
swapped lines, numeric perturbation; npz: a changed JSON header or member)."""

from __future__ import annotations

import json
import random
import re
from pathlib import Path
from typing import Any

import numpy as np

SPECIAL = ["nan", "NaN", "inf", "-inf", "1e308", "-1e308", "0", "-4", "-1", "1e-308", "99999999999999999999", ""]

def _lines(data: bytes) -> list[bytes]:
    return data.split(b"\n")


def m_truncate(data: bytes, rng: random.Random) -> bytes:
    return data[: rng.randrange(0, max(1, len(data)))]


def m_bitflip(data: bytes, rng: random.Random) -> bytes:
    if not data:
        return data
    b = bytearray(data)
    for _ in range(rng.choice([1, 1, 2, 8, 32])):
        i = rng.randrange(len(b))
        b[i] ^= 1 << rng.randrange(8)
    return bytes(b)


def m_random_bytes(data: bytes, rng: random.Random) -> bytes:
    chunk = bytes(rng.randrange(256) for _ in range(rng.choice([1, 4, 16, 256])))
    i = rng.randrange(len(data) + 1)
    if rng.random() < 0.5:
        return data[:i] + chunk + data[i:]
    return data[:i] + chunk + data[i + len(chunk):]


def m_delete_line(data: bytes, rng: random.Random) -> bytes:
    ls = _lines(data)
    for _ in range(rng.choice([1, 1, 3])):
        if ls:
            del ls[rng.randrange(len(ls))]
    return b"\n".join(ls)


def m_duplicate_line(data: bytes, rng: random.Random) -> bytes:
    ls = _lines(data)
    i = rng.randrange(len(ls))
    ls[i:i] = [ls[i]] * rng.choice([1, 2, 50])
    return b"\n".join(ls)


def m_swap_lines(data: bytes, rng: random.Random) -> bytes:
    ls = _lines(data)
    i, j = rng.randrange(len(ls)), rng.randrange(len(ls))
    ls[i], ls[j] = ls[j], ls[i]
    return b"\n".join(ls)


_NUM = re.compile(rb"-?\d+(?:\.\d+)?(?:[eE][-+]?\d+)?")


def m_number(data: bytes, rng: random.Random) -> bytes:
    spans = [m.span() for m in _NUM.finditer(data[:200_000])]
    if not spans:
        return m_bitflip(data, rng)
    out = data
    for _ in range(rng.choice([1, 1, 2, 5])):
        a, b = rng.choice(spans)
        tok = out[a:b]
        if rng.random() < 0.3 and tok.lstrip(b"-"):  # negate (negative lengths, counts)
            new = tok[1:] if tok.startswith(b"-") else b"-" + tok
        else:
            new = rng.choice(SPECIAL).encode()
        out = out[:a] + new + out[b:]
        spans = [m.span() for m in _NUM.finditer(out[:200_000])] or spans
    return out


TEXT_MUTATIONS = [m_truncate, m_bitflip, m_random_bytes, m_delete_line, m_duplicate_line, m_swap_lines, m_number,
                  m_number, m_number]
BINARY_MUTATIONS = [m_truncate, m_bitflip, m_bitflip, m_random_bytes]


def _json_mutate(obj: Any, rng: random.Random) -> Any:
    """A JSON value with one key dropped or one value replaced by another type (recursing into dicts)."""
    replacements: list[Any] = [None, -1, 0, 7, 1e308, "1", "x", [], {}, [1, 2, 3], True, -1e308]
    if isinstance(obj, dict) and obj:
        key = rng.choice(list(obj))
        out = dict(obj)
        r = rng.random()
        if r < 0.2:
            del out[key]
        elif r < 0.6 and isinstance(obj[key], (dict, list)):
            out[key] = _json_mutate(obj[key], rng)
        else:
            out[key] = rng.choice(replacements)
        return out
    if isinstance(obj, list) and obj:
        out = list(obj)
        i = rng.randrange(len(out))
        out[i] = _json_mutate(out[i], rng) if isinstance(out[i], (dict, list)) else rng.choice(replacements)
        return out
    return rng.choice(replacements)


def npz_mutation(data: bytes, rng: random.Random, work: Path) -> bytes:
    """An npz whose JSON header or one member is changed (or bytes, a third of the time)."""
    if rng.random() < 0.34:
        return rng.choice(BINARY_MUTATIONS)(data, rng)
    src = work / "src.npz"
    src.write_bytes(data)
    with np.load(src) as z:
        arrays = {k: z[k] for k in z.files}
    header = json.loads(str(arrays["header"][()]))
    if rng.random() < 0.6:
        arrays["header"] = np.array(json.dumps(_json_mutate(header, rng)))
    else:
        key = rng.choice([k for k in arrays if k != "header"])
        a = arrays[key]
        choice = rng.randrange(6)
        if choice == 0:
            arrays[key] = a.reshape(-1)[: max(0, a.size - 1)]
        elif choice == 1:
            arrays[key] = np.full(a.shape, np.nan)
        elif choice == 2:
            arrays[key] = a.astype(str)
        elif choice == 3:
            arrays[key] = np.array([{"x": 1}], dtype=object)
        elif choice == 4:
            del arrays[key]
        else:
            arrays[key] = a.astype(np.complex128) * 1j
    out = work / "out.npz"
    np.savez(out, **arrays)  # allow_pickle: the object-dtype member is written on purpose
    return out.read_bytes()
