"""Export a plan for ground stations and GIS tools: a registry of formats by name, one module per format.

``export(plan, ["waypoints", "csv"], "mission/")`` renders every file in memory first (so bad input writes
nothing), then writes each one atomically and returns their paths. See docs/export.md.
"""

from __future__ import annotations

from pathlib import Path

from thetaplan.atomic import all_or_nothing, check_targets, write_atomic, write_text_atomic
from thetaplan.errors import InputError
from thetaplan.export.base import FORMATS, ExportOptions, Format, register
# The modules register themselves, in this order (the order of `--format all`).
from thetaplan.export import waypoints, qgcplan, geojson, kml, csv_table, parm  # noqa: F401, I001
from thetaplan.plans import Plan
from thetaplan.site.geodesy import LocalFrame

__all__ = ["FORMATS", "ExportOptions", "Format", "register", "render", "export", "parse_formats", "write_files"]


def parse_formats(text: str) -> list[str]:
    """``"all"`` or a comma-separated list of format names → the names, checked against the registry."""
    names = list(FORMATS) if text.strip() == "all" else [t.strip() for t in text.split(",") if t.strip()]
    unknown = [n for n in names if n not in FORMATS]
    if unknown or not names:
        raise InputError.for_argument("format", f"unknown format {', '.join(unknown) or text!r}; "
                                           f"choose from {', '.join(FORMATS)} or all")
    return names


def render(plan: Plan, names: list[str], options: ExportOptions = ExportOptions(),
           source: str | None = None) -> dict[str, str | bytes]:
    """The files of formats ``names`` as ``{file name: text or bytes}``, nothing written yet."""
    formats = [FORMATS[n] for n in names]
    needs_origin = any(f.geographic for f in formats)
    frame = LocalFrame.of(plan.scenario, source) if needs_origin or plan.scenario.origin is not None else None
    files: dict[str, str | bytes] = {}
    for fmt in formats:
        files.update(fmt.render(plan, frame, options))
    return files


def write_files(files: dict[str, str | bytes], out_dir: str | Path) -> list[Path]:
    """Write rendered ``files`` (text or bytes) into ``out_dir``: every target checked first, then all written or
    none."""
    paths = {Path(out_dir) / name: content for name, content in files.items()}
    check_targets(paths, None)
    with all_or_nothing():
        return [_write(path, content) for path, content in paths.items()]


def export(plan: Plan, names: list[str], out_dir: str | Path, options: ExportOptions = ExportOptions(),
           source: str | None = None) -> list[Path]:
    """Render formats ``names`` and write them into ``out_dir`` (all or nothing); returns the paths written."""
    return write_files(render(plan, names, options, source), out_dir)


def _write(path: Path, content: str | bytes) -> Path:
    if isinstance(content, bytes):
        return write_atomic(path, lambda tmp: tmp.write_bytes(content))
    return write_text_atomic(path, content)
