"""Helpers shared by the bad-input and fuzz tests: the bridge scenario as data, writers for YAML, JSON and TOML."""

from __future__ import annotations

import copy
import json
import math
from pathlib import Path
from typing import Any

import yaml

from thetaplan.site.load import embedded_scenario_path


def bridge_data() -> dict[str, Any]:
    """A fresh copy of the embedded bridge scenario as plain data."""
    return copy.deepcopy(_BRIDGE)


_BRIDGE = yaml.safe_load(embedded_scenario_path().read_text())


def toml_value(value: Any) -> str:
    """``value`` as a TOML inline value (inline tables and arrays; nan and inf as TOML spells them)."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float) and not math.isfinite(value):
        return "nan" if math.isnan(value) else ("inf" if value > 0 else "-inf")
    if isinstance(value, (int, float)):
        return repr(value)
    if isinstance(value, str):
        return json.dumps(value)
    if isinstance(value, list):
        return "[" + ", ".join(toml_value(v) for v in value) + "]"
    if isinstance(value, dict):
        return "{" + ", ".join(f"{json.dumps(str(k))} = {toml_value(v)}" for k, v in value.items()) + "}"
    raise TypeError(type(value))


def dumps(data: Any, suffix: str) -> str:
    """``data`` as the text of a ``.yaml``, ``.json`` or ``.toml`` file."""
    if suffix == ".json":
        return json.dumps(data)
    if suffix == ".toml":
        return "".join(f"{json.dumps(str(k))} = {toml_value(v)}\n" for k, v in data.items())
    return yaml.safe_dump(data, default_flow_style=None, sort_keys=False)


def write(path: Path, data: Any) -> Path:
    path.write_text(dumps(data, path.suffix))
    return path
