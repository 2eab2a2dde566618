"""The file readers: a user's file as text (bounded, UTF-8), and YAML, TOML or JSON parsed from it, refusing a key
given twice (scenarios, plan files, map files, QGC missions).

Python's JSON parser keeps the last of two equal keys silently. The fast C parser finds a duplicate through
``object_pairs_hook``; then (only for such a file) the pure-Python parser, which knows where each object starts, is
run to find the lines of both.
"""

from __future__ import annotations

import json
import json.decoder
import json.scanner
import re
import stat
import tomllib
from pathlib import Path
from typing import Any

import yaml

from thetaplan.errors import InputError, printable

# Input limits (docs/errors.md): larger files are refused as absurd, not run into overflow.
MAX_FILE_BYTES = 64 * 2**20
MAX_VALUES = 2_000_000  # values (numbers, strings, lists, mappings) in one parsed file; stops YAML alias bombs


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


def read_text(path: Path) -> str:
    """The file's text; :class:`InputError` for a missing, special, huge, unreadable, non-UTF-8 or empty file."""
    try:
        info = path.stat()
    except FileNotFoundError:
        raise InputError(path, None, "file not found") from None
    except OSError as exc:
        raise InputError(path, None, f"cannot be read: {exc.strerror or exc}") from None
    if stat.S_ISDIR(info.st_mode):
        raise InputError(path, None, "is a directory, expected a file")
    if not stat.S_ISREG(info.st_mode):
        raise InputError(path, None, "is not a regular file (a FIFO, device or socket), expected a file")
    if info.st_size > MAX_FILE_BYTES:
        raise InputError(path, None, f"file is too large ({info.st_size:,} bytes, at most {MAX_FILE_BYTES:,})")
    try:
        raw = path.read_bytes()
    except OSError as exc:
        raise InputError(path, None, f"cannot be read: {exc.strerror or exc}") from None
    try:
        text = raw.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        raise InputError(path, f"byte {exc.start}", "file is not valid UTF-8 text") from None
    if not text.strip():
        raise InputError(path, None, "file is empty")
    return text


def _check_size(data: Any, path: Path) -> None:
    """Refuse parsed data with more than :data:`MAX_VALUES` values (YAML aliases can make a tiny file huge)."""
    stack, count = [data], 0
    while stack:
        item = stack.pop()
        count += 1
        if count > MAX_VALUES:
            why = " (repeated or self-referring aliases?)" if _kind(path) == "YAML" else ""
            raise InputError(path, None, f"holds more than {MAX_VALUES:,} values{why}")
        if isinstance(item, dict):
            stack.extend(item.values())
        elif isinstance(item, list):
            stack.extend(item)


_YAML_MERGE = "tag:yaml.org,2002:merge"


class _YamlLoader(getattr(yaml, "CSafeLoader", yaml.SafeLoader)):  # type: ignore[misc]
    """yaml's safe loader (libyaml's when present) refusing a key given twice in one mapping (PyYAML keeps the last).
    ``<<`` merge keys may still be overridden, as YAML intends."""

    def construct_mapping(self, node: yaml.Node, deep: bool = False) -> dict[Any, Any]:
        if isinstance(node, yaml.MappingNode):
            lines: dict[Any, int] = {}
            for key_node, _ in node.value:
                if key_node.tag == _YAML_MERGE:
                    continue
                key, line = self.construct_object(key_node, deep=True), key_node.start_mark.line + 1
                try:
                    if key in lines:
                        raise DuplicateKey(key, lines[key], line)
                    lines[key] = line
                except TypeError:  # an unhashable key: the constructor reports it
                    continue
        return super().construct_mapping(node, deep=deep)


def _yaml_load(text: str, path: Path) -> Any:
    """YAML, bounded like JSON: the events are counted (libyaml, fast) before anything is built, so a file holding
    millions of values is refused in seconds instead of being composed into gigabytes."""
    for count, _ in enumerate(yaml.parse(text, Loader=_YamlLoader), start=1):
        if count > 2 * MAX_VALUES:  # a scalar is one event, a collection two
            raise InputError(path, None, f"holds more than {MAX_VALUES:,} values")
    return yaml.load(text, Loader=_YamlLoader)  # noqa: S506 (a SafeLoader subclass)


def _kind(path: Path) -> str:
    return {".json": "JSON", ".toml": "TOML"}.get(path.suffix.lower(), "YAML")


def _parse_text(text: str, path: Path) -> Any:
    kind = _kind(path)
    try:
        if kind == "JSON":
            return json_load(text)
        if kind == "TOML":
            return tomllib.loads(text)
        return _yaml_load(text, path)
    except DuplicateKey as exc:
        raise duplicate_key_error(exc, path) from None
    except json.JSONDecodeError as exc:
        raise InputError(path, f"line {exc.lineno}", f"invalid JSON: {exc.msg}") from None
    except tomllib.TOMLDecodeError as exc:
        where = re.search(r"\(at line (\d+), column \d+\)", str(exc))
        problem = re.sub(r"\s*\(at (line \d+, column \d+|end of document)\)", "", str(exc))
        raise InputError(path, f"line {where.group(1)}" if where else None, f"invalid TOML: {problem}") from None
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f"line {mark.line + 1}" if mark is not None else None
        problem = getattr(exc, "problem", None) or str(exc).splitlines()[0]
        raise InputError(path, where, f"invalid YAML: {problem}") from None
    except RecursionError:
        raise InputError(path, None, f"invalid {kind}: nested too deeply") from None
    except (ValueError, TypeError, OverflowError) as exc:  # e.g. a YAML date such as 2024-13-45
        raise InputError(path, None, f"invalid {kind}: {exc}") from None


def read_mapping(path: Path) -> Any:
    """Parse a YAML, TOML or JSON file by its extension (YAML for anything else)."""
    data = _parse_text(read_text(path), path)
    _check_size(data, path)
    return data
