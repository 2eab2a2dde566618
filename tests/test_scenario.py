import json

import pytest
import yaml

from thetaplan.errors import InputError
from thetaplan.site.load import embedded_scenario_path, load_scenario

TOML = """
name = "tiny"
bounds = { x = [0, 100], y = [0, 100], z = [0, 50] }
start = [10, 10, 20]
target = [90, 90, 20]
altitude = { min = 10, max = 30 }
formation = { offsets = [[1, 0, 0], [-1, 0, 0]], uav_radius = 0.5 }

[[obstacles]]
center = [50, 50, 0]
radius = 4
height = 20
"""


def test_yaml_toml_and_json_give_the_same_scenario(tmp_path, tiny):
    data = tiny.model_dump(mode="json")
    (tmp_path / "s.yaml").write_text(yaml.safe_dump(data))
    (tmp_path / "s.json").write_text(json.dumps(data))
    (tmp_path / "s.toml").write_text(TOML)
    loaded = [load_scenario(tmp_path / f"s.{ext}") for ext in ("yaml", "json", "toml")]
    assert all(s.model_dump() == tiny.model_dump() for s in loaded)


def test_embedded_bridge_is_the_papers_site(bridge):
    assert embedded_scenario_path().name == "bridge.yaml"
    assert bridge.start == [40, 8, 30] and bridge.target == [64, 108, 34]
    assert (bridge.altitude.min, bridge.altitude.max) == (28, 32)
    assert bridge.centers.shape == (10, 3) and bridge.offsets.shape == (3, 3)
    assert bridge.axes == "NEU" and bridge.formation.orientation == "fixed"


@pytest.mark.parametrize(
    "change, field, words",
    [
        ({"obstacles": [{"center": [50, 50, 0], "radius": -1, "height": 20}]}, "obstacles[0].radius", "greater than 0"),
        ({"bounds": {"x": [100, 0], "y": [0, 100], "z": [0, 50]}}, "bounds.x", "less than max"),
        ({"start": [10, 10, float("nan")]}, "start[2]", "finite"),
        ({"colour": "red"}, "colour", "unknown key"),
        ({"target": [200, 10, 20]}, "target", "outside the bounds"),
        ({"formation": {"offsets": []}}, "formation.offsets", "at least 1 UAV"),
        ({"formation": {"offsets": [[1, 0, 0], [1, 0, 0]]}}, "formation.offsets[1]", "duplicates"),
        ({"altitude": {"min": "low", "max": 30}}, "altitude.min", "number"),
    ],
)
def test_bad_fields_are_named(tmp_path, tiny, change, field, words):
    data = {**tiny.model_dump(mode="json", exclude={"planner"}), **change}
    path = tmp_path / "bad.json"
    path.write_text(json.dumps(data))
    with pytest.raises(InputError) as err:
        load_scenario(path)
    line = err.value.line()
    assert line.startswith(f"{path}: {field}: ") and words in line, line
