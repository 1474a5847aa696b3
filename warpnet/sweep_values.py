"""The values of a sweep's ``--set KEY=V1,V2,...``: each value read as TOML reads it, commas inside brackets or
quotes kept (:mod:`warpnet.sweep` makes the variants from them)."""

from __future__ import annotations


def parse_value(text: str):
    """A swept value as TOML reads it (``12``, ``1e-4``, ``true``, ``[1, 0, 0]``, ``"box"``), else the bare text."""
    from .scenes.schema import tomllib

    text = text.strip()
    if tomllib is not None:
        try:
            return tomllib.loads(f"v = {text}")["v"]
        except tomllib.TOMLDecodeError:
            pass
    return text


def parse_assignment(text: str) -> tuple[str, list]:
    """``"key=v1,v2,..."`` -> (key, [v1, v2, ...]); commas inside brackets or quotes do not split."""
    key, sep, values = text.partition("=")
    key = key.strip()
    if not sep or not key or not values.strip():
        raise ValueError(f"--set {text!r}: expected KEY=V1,V2,... (e.g. segments=8,16)")
    parts, depth, quote, cur = [], 0, None, []
    for ch in values:
        if quote:
            quote = None if ch == quote else quote
        elif ch in "\"'":
            quote = ch
        elif ch == "[":
            depth += 1
        elif ch == "]":
            depth -= 1
        elif ch == "," and depth == 0:
            parts.append("".join(cur))
            cur = []
            continue
        cur.append(ch)
    parts.append("".join(cur))
    if any(not p.strip() for p in parts):
        raise ValueError(f"--set {text!r}: an empty value")
    return key, [parse_value(p) for p in parts]
