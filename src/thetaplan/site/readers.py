"""JSON that refuses a key given twice, for every JSON file a user gives (scenarios, map files, QGC missions).

Python's parser keeps the last of two equal keys silently. The fast C parser finds a duplicate through
``object_pairs_hook``; then (only for such a file) the pure-Python parser, which knows where each object starts, is
run to find the lines of both.
"""

from __future__ import annotations

import json
import json.decoder
import json.scanner
from pathlib import Path
from typing import Any

from thetaplan.errors import InputError, printable


class DuplicateKey(Exception):
    """A mapping gives ``key`` twice, at 1-based lines ``first`` and ``second``."""

    def __init__(self, key: Any, first: int, second: int):
        super().__init__(key, first, second)
        self.key, self.first, self.second = key, first, second


class _JsonDecoder(json.JSONDecoder):
    """JSON refusing a key given twice in one object. The fast C parser finds it; then the pure-Python parser, which
    knows where each object starts, is run to find the lines of both (only for a file that has one)."""

    def __init__(self, locate: bool = False):
        super().__init__(object_pairs_hook=self._pairs)
        if locate:
            self._parse_object = self.parse_object
            self.parse_object = self._located_object
            self.scan_once = json.scanner.py_make_scanner(self)

    @staticmethod
    def _pairs(pairs: list[tuple[str, Any]]) -> dict[str, Any]:
        out = dict(pairs)
        if len(out) != len(pairs):
            seen: set[str] = set()
            key = next(k for k, _ in pairs if k in seen or seen.add(k))
            raise DuplicateKey(key, 0, 0)
        return out

    def _located_object(self, s_and_end, strict, scan_once, object_hook, object_pairs_hook, memo=None, _w=None):
        start = s_and_end[1] - 1  # at the "{"
        try:
            return self._parse_object(s_and_end, strict, scan_once, object_hook, object_pairs_hook, memo)
        except DuplicateKey as exc:
            if exc.first:
                raise
            first, second = _json_key_offsets(s_and_end[0], start, exc.key)
            raise DuplicateKey(exc.key, _line(s_and_end[0], first), _line(s_and_end[0], second)) from None


def _line(text: str, offset: int) -> int:
    return text.count("\n", 0, offset) + 1


def _json_key_offsets(text: str, start: int, key: str) -> tuple[int, int]:
    """Offsets of the first two occurrences of ``key`` as a key of the object starting at ``text[start]``."""
    found, depth, i = [], 0, start
    while i < len(text) and len(found) < 2:
        c = text[i]
        if c == '"':
            value, end = json.decoder.scanstring(text, i + 1)
            if depth == 1 and value == key and text[end:].lstrip().startswith(":"):
                found.append(i)
            i = end
            continue
        depth += c in "{[" or -(c in "}]")
        i += 1
    return (found + [start, start])[0], (found + [start, start])[1]


def json_load(text: str) -> Any:
    try:
        return json.loads(text, cls=_JsonDecoder)
    except DuplicateKey:
        return json.loads(text, cls=_JsonDecoder, locate=True)


def duplicate_key_error(exc: DuplicateKey, path: Path) -> InputError:
    """The one-line error for a key given twice in ``path``."""
    return InputError(path, f"line {exc.second}", f"key {printable(repr(exc.key))[:80]} given twice (lines "
                      f"{exc.first} and {exc.second}): remove one")


def parse_json(text: str, path: Path) -> Any:
    """JSON text from ``path``: every problem (syntax, a key given twice, nesting) one :class:`InputError`."""
    try:
        return json_load(text)
    except DuplicateKey as exc:
        raise duplicate_key_error(exc, path) from None
    except json.JSONDecodeError as exc:
        raise InputError(path, f"line {exc.lineno}", f"invalid JSON: {exc.msg}") from None
    except RecursionError:
        raise InputError(path, None, "invalid JSON: nested too deeply") from None
