"""Every broken scenario, plan file or option: exit status 2, one stderr line naming the file, the field and the
problem, no traceback, nothing written. Each case mutates the bridge scenario (or a small plan of it) a little."""

from __future__ import annotations

import json
import math
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable

import pytest
from typer.testing import CliRunner

from badfiles import bridge_data, dumps, write
from thetaplan.cli import app
from thetaplan.planner import plan
from thetaplan.site.load import load_scenario

runner = CliRunner()
NAN, INF = math.nan, math.inf


def at(path: str, value: Any = ...) -> Callable[[dict], None]:
    """A mutation setting (or, with no value, deleting) the item at a dotted ``path`` such as ``obstacles.0.radius``."""

    def mutate(data: dict) -> None:
        *parents, last = [int(p) if p.isdigit() else p for p in path.split(".")]
        for p in parents:
            data = data[p]
        if value is ...:
            del data[last]
        else:
            data[last] = value

    return mutate


@dataclass(frozen=True)
class Case:
    id: str
    make: Callable[[Path], list[str]]  # writes its files into the folder, returns the CLI arguments
    field: str | None  # text the message must contain besides the file (None: a file-level problem)
    word: str  # a word of the problem
    names: str | None = None  # what the message must name instead of the file (an option); None: the file


def scenario(*mutations: Callable[[dict], None], suffix: str = ".yaml") -> Callable[[Path], list[str]]:
    def make(folder: Path) -> list[str]:
        data = bridge_data()
        for m in mutations:
            m(data)
        return ["plan", str(write(folder / f"site{suffix}", data)), *_FAST]

    return make


def raw(content: str | bytes, name: str = "site.yaml") -> Callable[[Path], list[str]]:
    def make(folder: Path) -> list[str]:
        path = folder / name
        path.write_bytes(content.encode() if isinstance(content, str) else content)
        return ["plan", str(path), *_FAST]

    return make


def special(kind: str) -> Callable[[Path], list[str]]:
    def make(folder: Path) -> list[str]:
        path = folder / "site.yaml"
        if kind == "directory":
            path.mkdir()
        elif kind == "fifo":
            os.mkfifo(path)
        elif kind == "through-a-file":
            write(path, bridge_data())
            path = path / "x.yaml"
        return ["plan", str(path), *_FAST]

    return make


def options(*args: str) -> Callable[[Path], list[str]]:
    return lambda folder: ["plan", *args]


def plan_file(mutate: Callable[[dict], None], name: str = "plan.json") -> Callable[[Path], list[str]]:
    def make(folder: Path) -> list[str]:
        data = json.loads(json.dumps(_PLAN))
        mutate(data)
        path = folder / name
        path.write_text(json.dumps(data))
        return ["validate", "--plan", str(path)]

    return make


def plan_against(mutate: Callable[[dict], None]) -> Callable[[Path], list[str]]:
    """A valid plan checked against a different scenario."""

    def make(folder: Path) -> list[str]:
        (folder / "plan.json").write_text(json.dumps(_PLAN))
        data = bridge_data()
        mutate(data)
        return ["validate", str(write(folder / "site.yaml", data)), "--plan", str(folder / "plan.json")]

    return make


_FAST = ["--particles", "4", "--iterations", "2"]
_PLAN = plan(load_scenario(), particles=6, iterations=2, seed=0).to_dict()
_WALL = [{"center": [x, 70, 0], "radius": 5, "height": 40} for x in range(0, 101, 10)]


def _mutate_uav_path(data: dict) -> None:
    data["uavs"][1]["path"][3][0] += 1.0


CASES = [
    # syntax, encoding, and files that are not scenario files
    Case("yaml-syntax", raw("name: bridge\nbounds: {x: [0, 101]\nstart: [1, 2, 3]\n"), "line", "YAML"),
    Case("yaml-tab-indent", raw("name: bridge\nbounds:\n\tx: [0, 1]\n"), "line", "YAML"),
    Case("json-syntax", raw('{"name": "bridge", "bounds": {"x": [0, 101],}}', "site.json"), "line", "JSON"),
    Case("toml-syntax", raw('name = "bridge"\nbounds = {x = [0, 101]\n', "site.toml"), "line", "TOML"),
    Case("json-truncated", raw(dumps(bridge_data(), ".json")[:200], "site.json"), "line", "JSON"),
    Case("empty-file", raw(""), None, "empty"),
    Case("blank-json", raw("  \n\n", "site.json"), None, "empty"),
    Case("not-utf8", raw(b"name: br\xffdge\n"), "byte 8", "UTF-8"),
    Case("top-level-list", raw("- 1\n- 2\n"), "(top level)", "mapping"),
    Case("directory", special("directory"), None, "directory"),
    Case("fifo", special("fifo"), None, "regular file"),
    Case("path-through-a-file", special("through-a-file"), None, "Not a directory"),
    # wrong types
    Case("radius-string", scenario(at("obstacles.0.radius", "5")), "obstacles[0].radius", "number"),
    Case("radius-bool", scenario(at("obstacles.0.radius", True)), "obstacles[0].radius", "number"),
    Case("start-two-numbers", scenario(at("start", [40, 8])), "start", "at least 3"),
    Case("bounds-string", scenario(at("bounds.x", "0..101")), "bounds.x", "list"),
    Case("offsets-mapping", scenario(at("formation.offsets", {"a": 1})), "formation.offsets", "list"),
    Case("particles-float", scenario(at("planner", {"particles": 2.5})), "planner.particles", "integer"),
    Case("name-number", scenario(at("name", 7)), "name", "string"),
    # NaN and infinity in each syntax
    Case("yaml-nan", raw(dumps(bridge_data(), ".yaml").replace("radius: 5", "radius: .nan", 1)),
         "obstacles[0].radius", "finite"),
    Case("yaml-inf", scenario(at("start", [40, 8, INF])), "start[2]", "finite"),
    Case("json-nan", scenario(at("bounds.y", [0, NAN]), suffix=".json"), "bounds.y[1]", "finite"),
    Case("json-infinity", scenario(at("obstacles.2.height", INF), suffix=".json"), "obstacles[2].height", "finite"),
    Case("toml-nan", scenario(at("target", [64, NAN, 34]), suffix=".toml"), "target[1]", "finite"),
    Case("params-nan", scenario(at("planner", {"params": {"inertia": NAN}})), "planner.params.inertia", "finite"),
    # missing and unknown keys
    Case("missing-bounds", scenario(at("bounds")), "bounds", "missing"),
    Case("missing-radius", scenario(at("obstacles.3.radius")), "obstacles[3].radius", "missing"),
    Case("unknown-key", scenario(at("obstacle", [])), "obstacle", "unknown"),
    Case("unknown-key-with-markup", raw(dumps(bridge_data(), ".yaml") + '"[bold red]x[/]": 1\n'), "[bold red]x[/]",
         "unknown"),
    Case("yaml-number-as-text", raw(dumps(bridge_data(), ".yaml").replace("radius: 5", "radius: 5e0", 1)),
         "obstacles[0].radius", "without quotes"),
    Case("unknown-nested-key", scenario(at("formation.spacing", 3)), "formation.spacing", "unknown"),
    # obstacles
    Case("no-obstacles", scenario(at("obstacles", [])), "obstacles", "empty"),
    Case("zero-radius", scenario(at("obstacles.1.radius", 0)), "obstacles[1].radius", "greater than 0"),
    Case("negative-radius", scenario(at("obstacles.1.radius", -3)), "obstacles[1].radius", "greater than 0"),
    Case("huge-radius", scenario(at("obstacles.4.radius", 500)), "obstacles[4].radius", "huge"),
    Case("top-below-base", scenario(at("obstacles.0.height", 0)), "obstacles[0].height", "above the base"),
    # bounds
    Case("bounds-reversed", scenario(at("bounds.x", [101, 0])), "bounds.x", "reversed"),
    Case("bounds-zero-size", scenario(at("bounds.y", [5, 5])), "bounds.y", "zero size"),
    Case("bounds-below-ground", scenario(at("bounds.z", [-5, 40])), "bounds.z", "ground"),
    # start and target
    Case("start-outside", scenario(at("start", [40, 200, 30])), "start", "outside the bounds"),
    Case("target-outside", scenario(at("target", [-1, 108, 34])), "target", "outside the bounds"),
    Case("target-on-ground", scenario(at("target", [64, 108, 0])), "target", "ground"),
    Case("start-inside-obstacle", scenario(at("start", [48, 41, 30])), "start", "inside obstacles[0]"),
    Case("target-inside-obstacle", scenario(at("target", [60, 80, 34])), "target", "inside obstacles[1]"),
    # altitude band
    Case("band-inverted", scenario(at("altitude", {"min": 32, "max": 28})), "altitude", "inverted"),
    Case("band-empty", scenario(at("altitude", {"min": 30, "max": 30})), "altitude", "empty"),
    Case("band-above-bounds", scenario(at("altitude", {"min": 35, "max": 45})), "altitude", "within bounds.z"),
    # formation
    Case("no-uav", scenario(at("formation.offsets", [])), "formation.offsets", "at least 1 UAV"),
    Case("coincident-offsets", scenario(at("formation.offsets", [[0, 0, 0], [3, 0, 0], [0, 0, 0]])),
         "formation.offsets[2]", "duplicates"),
    Case("offsets-too-close", scenario(at("formation.offsets", [[0, 0, 0], [0.6, 0, 0]])),
         "formation.offsets[1]", "collide"),
    Case("formation-too-large", scenario(at("formation.offsets", [[0, -80, 0], [0, 80, 0]])),
         "formation.offsets", "does not fit"),
    Case("uav-radius-negative", scenario(at("formation.uav_radius", -0.5)), "formation.uav_radius", "greater than 0"),
    Case("orientation-unknown", scenario(at("formation.orientation", "spin")), "formation.orientation", "fixed"),
    # planner section
    Case("planner-zero-particles", scenario(at("planner", {"particles": 0})), "planner.particles", "greater than"),
    Case("planner-zero-iterations", scenario(at("planner", {"iterations": 0})), "planner.iterations", "greater"),
    Case("planner-zero-waypoints", scenario(at("planner", {"waypoints": 0})), "planner.waypoints", "greater"),
    Case("planner-zero-subdivisions", scenario(at("planner", {"subdivisions": 0})), "planner.subdivisions",
         "greater"),
    Case("planner-absurd-particles", scenario(at("planner", {"particles": 10**9})), "planner.particles",
         "less than"),
    Case("planner-negative-weight", scenario(at("planner", {"weights": {"violation": -1}})),
         "planner.weights.violation", "greater than or equal to 0"),
    Case("planner-unknown-algorithm", scenario(at("planner", {"algorithm": "simplex"})), "planner.algorithm",
         "unknown algorithm"),
    Case("planner-unknown-param", scenario(at("planner", {"params": {"temperature": 3}})),
         "planner.params.temperature", "unknown parameter"),
    Case("planner-param-type", scenario(at("planner", {"params": {"per_dimension_random": 1}})),
         "planner.params.per_dimension_random", "expected bool"),
    Case("planner-unknown-violation", scenario(at("planner", {"violation": "soft"})), "planner.violation", "exact"),
    # command-line options
    Case("option-particles-0", options("--particles", "0"), "--particles", "greater than", names="--particles"),
    Case("option-iterations-0", options("--iterations", "0"), "--iterations", "greater", names="--iterations"),
    Case("option-waypoints-0", options("--waypoints", "0"), "--waypoints", "greater", names="--waypoints"),
    Case("option-subdivisions-0", options("--subdivisions", "0"), "--subdivisions", "greater", names="--subdivisions"),
    Case("option-seed-negative", options("--seed", "-1"), "--seed", "greater", names="--seed"),
    Case("option-algorithm", options("--algorithm", "simplex"), "--algorithm", "unknown", names="--algorithm"),
    Case("option-violation", options("--violation", "soft"), "--violation", "exact", names="--violation"),
    Case("option-particles-text", options("--particles", "many"), "--particles", "integer", names="--particles"),
    Case("option-unknown", options("--swarm", "3"), "--swarm", "no such option", names="--swarm"),
    Case("option-algorithm-vs-file-params", lambda folder: ["plan", str(write(folder / "site.yaml", {
        **bridge_data(), "planner": {"params": {"increment_clamp": 1.0}}})), "--algorithm", "pso"],
         "planner.params.increment_clamp", "unknown parameter"),
    Case("option-out-directory", lambda folder: ["plan", "-o", str(folder), *_FAST], "--out", "directory"),
    Case("option-out-is-input", lambda folder: ["plan", str(write(folder / "site.yaml", bridge_data())), "-o",
                                                str(folder / "site.yaml"), *_FAST], "--out", "input file"),
    # certain findings: planning cannot succeed
    Case("wall-across-the-site", scenario(at("obstacles", _WALL)), "obstacles", "wall"),
    Case("uav-starts-in-collision", scenario(at("start", [44, 35, 30])), "start", "certificate"),
    Case("band-out-of-reach", scenario(at("altitude", {"min": 38.5, "max": 40})), "altitude", "band"),
    # plan files
    Case("plan-empty", raw("", "plan.json"), None, "empty"),
    Case("plan-not-json-suffix", plan_file(lambda d: None, "plan.yaml"), None, "JSON"),
    Case("plan-json-syntax", lambda f: ["validate", "--plan", str(raw('{"format": 1,', "plan.json")(f)[1])],
         "line", "JSON"),
    Case("plan-wrong-format", plan_file(at("format", "something/2")), "format", "not a thetaplan plan"),
    Case("plan-missing-history", plan_file(at("history")), "history", "missing"),
    Case("plan-centroid-nan", plan_file(lambda d: d["centroid"][2].__setitem__(0, NAN)), "centroid[2][0]",
         "finite"),
    Case("plan-evaluations-string", plan_file(at("evaluations", "many")), "evaluations", "integer"),
    Case("plan-site-invalid", plan_file(at("site.obstacles.0.radius", -1)), "site.obstacles[0].radius",
         "greater than 0"),
    Case("plan-settings-absurd", plan_file(at("settings.particles", 0)), "settings.particles", "greater"),
    Case("plan-other-scenario-name", plan_file(at("scenario", "harbour")), "scenario", "another scenario"),
    Case("plan-centroid-not-at-start", plan_file(lambda d: d["centroid"][0].__setitem__(0, 41.0)), "centroid[0]",
         "start"),
    Case("plan-centroid-not-at-target", plan_file(lambda d: d["centroid"][-1].__setitem__(2, 33.0)),
         "centroid[", "target"),
    Case("plan-uav-path-altered", plan_file(_mutate_uav_path), "uavs[1].path", "does not match"),
    Case("plan-uav-count", plan_file(lambda d: d["uavs"].pop()), "uavs", "UAVs"),
    Case("plan-for-another-site", plan_against(at("obstacles.0.radius", 6)), "site.obstacles", "another scenario"),
]


@pytest.mark.parametrize("case", CASES, ids=[c.id for c in CASES])
def test_bad_input_exits_2_with_one_line(case: Case, tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.chdir(tmp_path)  # the default --out (plan.json) would land here
    args = case.make(tmp_path)
    if "-o" not in args and args[0] == "plan":
        args += ["-o", str(tmp_path / "out.json")]
    before = set(os.listdir(tmp_path))
    result = runner.invoke(app, args)
    lines = result.stderr.strip().splitlines()
    assert result.exit_code == 2, (result.exit_code, result.output, result.stderr)
    assert len(lines) == 1, lines
    line = lines[0]
    assert line.startswith("error: ")
    assert "Traceback" not in result.output + result.stderr
    named = case.names or next(a for a in args[1:] if "/" in a and not a.startswith("-"))
    if case.id.startswith("plan-") and "--plan" in args:
        named = args[args.index("--plan") + 1]
    assert named in line, line
    if case.field is not None:
        assert case.field in line, line
    assert case.word.lower() in line.lower(), line
    assert set(os.listdir(tmp_path)) == before, "nothing may be written"


def test_there_are_at_least_40_cases() -> None:
    assert len(CASES) >= 40


def test_the_unmutated_files_are_accepted(tmp_path: Path) -> None:
    for suffix in (".yaml", ".json", ".toml"):
        result = runner.invoke(app, ["validate", str(write(tmp_path / f"site{suffix}", bridge_data()))])
        assert result.exit_code == 0, result.stderr
    (tmp_path / "plan.json").write_text(json.dumps(_PLAN))
    result = runner.invoke(app, ["validate", str(tmp_path / "site.yaml"), "--plan", str(tmp_path / "plan.json")])
    assert result.exit_code in (0, 3), result.stderr  # 3: the tiny plan may collide; it is read all the same
