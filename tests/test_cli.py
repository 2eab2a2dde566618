import json

import pytest
import yaml
from typer.testing import CliRunner

from thetaplan.cli import app
from thetaplan.site.load import embedded_scenario_path

runner = CliRunner()
PLAN_KEYS = {"scenario", "algorithm", "seed", "centroid", "uavs", "cost", "feasible", "clearance", "history",
             "iterations_to_converge", "evaluations", "elapsed_s"}


def bridge_graph_evaluations() -> int:
    """The graph stage's cost evaluations on the bridge (3 routes × 3 cruise altitudes, then the refinement)."""
    from thetaplan.corridors import find_corridors
    from thetaplan.planner import PlannerSettings, build_problem
    from thetaplan.site.load import load_scenario

    bridge = load_scenario(embedded_scenario_path("bridge"))
    return find_corridors(build_problem(bridge, PlannerSettings.resolve(bridge))).evaluations


def test_the_script_builds_only_the_command_it_runs():
    from thetaplan import cli

    every = [c.callback.__name__ for c in app.registered_commands]
    with cli._only_the_command(["plan"]):
        assert [c.callback.__name__ for c in app.registered_commands] == ["plan"]
    with cli._only_the_command(["fly"]):  # registered under another name than its function's
        assert [c.callback.__name__ for c in app.registered_commands] == ["fly_command"]
    for first in ([], ["--help"], ["plna"]):  # help and typos need every command
        with cli._only_the_command(first):
            assert [c.callback.__name__ for c in app.registered_commands] == every
    assert [c.callback.__name__ for c in app.registered_commands] == every and len(every) == 10


def test_plan_writes_the_plan_file(tmp_path):
    out = tmp_path / "plan.json"
    r = runner.invoke(app, ["plan", "--particles", "20", "--iterations", "20", "--seed", "1", "--out", str(out)])
    data = json.loads(out.read_text())
    assert PLAN_KEYS <= data.keys()
    assert r.exit_code == (0 if data["feasible"] else 3), r.output
    assert data["scenario"] == "bridge" and data["evaluations"] == 400 + bridge_graph_evaluations()
    assert [u["name"] for u in data["uavs"]] == ["uav1", "uav2", "uav3"]
    assert all(len(u["path"]) == len(data["centroid"]) for u in data["uavs"])
    assert "cost J" in r.output and "feasible" in r.output and "lower bound" in r.output


def test_a_bad_thread_count_is_one_line_exit_2_and_nothing_written(tmp_path, monkeypatch):
    """THETAPLAN_THREADS is checked before planning, whichever kernel the plan would run (here NumPy)."""
    monkeypatch.setenv("THETAPLAN_KERNEL", "numpy")
    monkeypatch.setenv("THETAPLAN_THREADS", "two")
    out = tmp_path / "plan.json"
    r = runner.invoke(app, ["plan", "--particles", "20", "--iterations", "5", "--out", str(out)])
    assert r.exit_code == 2 and not out.exists()
    assert r.output.strip() == ("error: THETAPLAN_THREADS: expected a positive whole number of "
                                                 "threads, got 'two'")


def test_plan_on_spsos_pixel_site_reports_its_bound_and_no_mission(tmp_path):
    # a site in DEM pixels flies no mission (plans.with_certified_missions): the plan is written, exit 0, no traceback;
    # the terrain corridor stage gives the bound of the SPSO cost's length term (docs/bound.md)
    out = tmp_path / "plan.json"
    site = str(embedded_scenario_path("christmas-island-spso"))
    r = runner.invoke(app, ["plan", site, "--particles", "20", "--iterations", "5", "--out", str(out)])
    data = json.loads(out.read_text())
    assert r.exit_code == 0 and data["feasible"] and "mission" not in data, r.output
    assert data["bound"]["length"] == pytest.approx(925.06, abs=0.01) and "lower bound" in r.output


def test_a_colliding_plan_is_written_but_exits_3(tmp_path, bridge):
    # with no weight on violations the optimum is the straight line through the tower; theta-pso, unseeded, has no
    # corridor to fall back to (the default's fallback: tests/test_planner.py)
    data = bridge.model_dump(mode="json")
    data["planner"] = {"weights": {"violation": 0.0}}
    site = tmp_path / "site.yaml"
    site.write_text(yaml.safe_dump(data))
    out = tmp_path / "plan.json"
    r = runner.invoke(app, ["plan", str(site), "-a", "theta-pso", "--particles", "30", "--iterations", "60",
                            "--out", str(out)])
    assert r.exit_code == 3
    assert json.loads(out.read_text())["feasible"] is False
    assert "NOT collision-free" in r.output and "obstacle" in r.output and "--restarts 3" in r.output


def test_bad_input_exits_2_with_one_line_and_writes_nothing(tmp_path):
    site = tmp_path / "site.yaml"
    site.write_text("name: x\nbounds: [1, 2\n")
    out = tmp_path / "plan.json"
    r = runner.invoke(app, ["plan", str(site), "--out", str(out)])
    assert r.exit_code == 2
    assert "Traceback" not in r.output and str(site) in r.output and "invalid YAML" in r.output
    assert not out.exists()


def test_compile_without_numba_says_what_to_install(monkeypatch):
    from thetaplan.kernels import aot

    monkeypatch.setattr(aot, "key", lambda: None)  # as without numba installed
    result = runner.invoke(app, ["compile"])
    assert result.exit_code == 2
    assert result.output.strip() == ("error: compile: the kernels are compiled by numba: pip install "
                                     "'thetaplan[fast]'")
