"""Issue 17 (what a hostile tester broke) and issue 12 item 7, each case through the real command line.

Every test here failed before its fix. Refusals are exit 2 with one ``error:`` line and nothing written; signals are
sent to a real child process (``python -m thetaplan``).
"""

from __future__ import annotations

import json
import os
import stat
from pathlib import Path

import pytest
import yaml
from typer.testing import CliRunner

from badfiles import bridge_data, write
from thetaplan.cli import app
from thetaplan.planner import plan
from thetaplan.plans import site_digest
from thetaplan.site import readers
from thetaplan.site.load import embedded_scenario_path, load_scenario, parse_scenario

runner = CliRunner()
FAST = ["--particles", "4", "--iterations", "2"]


def invoke(*args: str):
    return runner.invoke(app, [str(a) for a in args])


def one_error(result, code: int = 2) -> str:
    """The single stderr line of a refusal (exit ``code``); no traceback."""
    assert result.exit_code == code, result.output
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: "), result.stderr
    assert "Traceback" not in result.output
    return lines[0]


@pytest.fixture(scope="module")
def feasible_plan():
    made = plan(load_scenario(), particles=20, iterations=30, seed=0)
    assert made.feasible, "refresh: pick a seed whose 20 × 30 bridge plan is collision-free"
    return made


@pytest.fixture
def plan_file(tmp_path, feasible_plan):
    return feasible_plan.write(tmp_path / "plan.json")


def _fifo(path: Path) -> Path:
    os.mkfifo(path)
    return path


# --- 1. output paths that are not regular files ------------------------------------------------------------------


def test_plan_refuses_to_replace_a_fifo_or_device(tmp_path):
    fifo = _fifo(tmp_path / "d")
    line = one_error(invoke("plan", "--out", fifo, *FAST))
    assert str(fifo) in line and "--out" in line and "not a regular file" in line
    assert stat.S_ISFIFO(os.stat(fifo).st_mode) and os.listdir(tmp_path) == ["d"]


@pytest.mark.skipif(os.geteuid() != 0, reason="mknod of a character device needs root")
def test_plan_and_show_refuse_a_character_device(tmp_path, plan_file):
    device = tmp_path / "d"
    os.mknod(device, 0o600 | stat.S_IFCHR, os.makedev(1, 3))  # like /dev/null
    one_error(invoke("plan", "--out", device, *FAST))
    one_error(invoke("show", plan_file, "--html", device))
    assert stat.S_ISCHR(os.stat(device).st_mode)


def test_every_multi_file_output_is_checked_before_anything_is_written(tmp_path, plan_file):
    export_dir, show_dir, sim_dir = tmp_path / "e", tmp_path / "s", tmp_path / "sim"
    for folder in (export_dir, show_dir, sim_dir):
        folder.mkdir()
    (export_dir / "bridge.kml").mkdir()  # a folder where the export wants a file (issue item 5)
    _fifo(show_dir / "bridge-top.png")
    _fifo(sim_dir / "error.png")
    assert "bridge.kml" in one_error(invoke("export", plan_file, "--out", export_dir))
    assert "bridge-top.png" in one_error(invoke("show", plan_file, "--out", show_dir))
    assert "error.png" in one_error(invoke("simulate", plan_file, "--out", sim_dir))
    assert sorted(os.listdir(export_dir)) == ["bridge.kml"]
    assert os.listdir(show_dir) == ["bridge-top.png"] and os.listdir(sim_dir) == ["error.png"]


def test_the_writer_itself_never_renames_over_a_special_file(tmp_path):
    from thetaplan.atomic import all_or_nothing, write_text_atomic
    from thetaplan.errors import InputError

    fifo = _fifo(tmp_path / "f")
    with pytest.raises(InputError, match="not a regular file"):
        write_text_atomic(fifo, "x")
    with pytest.raises(InputError), all_or_nothing():  # one bad target: none of the block's files appears
        write_text_atomic(tmp_path / "a.txt", "a")
        os.unlink(fifo)
        _fifo(tmp_path / "b.txt")
        write_text_atomic(tmp_path / "b.txt", "b")
    assert sorted(os.listdir(tmp_path)) == ["b.txt"]


# --- 2, 3. markup and control characters in user text -------------------------------------------------------------


def test_markup_in_output_paths_is_shown_literally(tmp_path, plan_file, monkeypatch):
    monkeypatch.chdir(tmp_path)
    r = invoke("plan", "--out", "[/]o.json", *FAST)
    assert r.exit_code in (0, 3) and "MarkupError" not in r.output and "[/]o.json" in r.output
    r = invoke("export", plan_file, "--out", "[bold]e", "--format", "csv")
    assert r.exit_code == 0 and "[bold]e/bridge-uav1.csv" in r.stdout
    r = invoke("validate", "--plan", plan_file)
    assert r.exit_code == 0
    r = invoke("show", plan_file, "--html", "[/]v.html")
    assert r.exit_code == 0 and "[/]v.html" in r.stdout


def test_markup_and_escapes_in_a_scenario_name_reach_neither_rich_nor_the_terminal(tmp_path):
    for name in ("[/]", "[link=file:///etc/passwd]x[/link]", "\x1b[31mred\x1b]0;T\x07"):
        data = bridge_data()
        data["name"] = name
        r = invoke("plan", write(tmp_path / "site.yaml", data), "--out", tmp_path / "p.json", *FAST)
        assert r.exit_code in (0, 3), r.output
        assert "\x1b" not in r.output and "\x07" not in r.output
        if name.startswith("["):
            assert name in r.stdout  # literally, not as markup (nor as a link)
        else:
            assert "\\x1b[31mred" in r.stdout


def test_mathtext_and_tags_in_a_name_are_drawn_as_text(tmp_path):
    data = bridge_data()
    data["name"] = "$\\frac{$ <a href='https://x'>x</a>"
    made = plan(parse_scenario(data), particles=4, iterations=2)
    r = invoke("show", made.write(tmp_path / "p.json"), "--out", tmp_path / "f", "--html", tmp_path / "v.html")
    assert r.exit_code == 0, r.output
    assert "&lt;a href=" in (tmp_path / "v.html").read_text()


def test_control_characters_in_an_unknown_key_are_shown_escaped(tmp_path):
    data = bridge_data()
    data["\x1b]0;T\x07\x1b[2Jkey"] = 1
    line = one_error(invoke("validate", write(tmp_path / "site.json", data)))
    assert "\\x1b]0;T\\x07\\x1b[2Jkey" in line and "unknown key" in line


# --- 4. outputs that would overwrite an input, and an earlier collision-free plan ---------------------------------


def test_show_and_simulate_do_not_overwrite_their_input(tmp_path, feasible_plan, monkeypatch):
    monkeypatch.chdir(tmp_path)
    plan_file = feasible_plan.write(tmp_path / "metrics.json")
    before = plan_file.read_bytes()
    assert "input file" in one_error(invoke("show", plan_file, "--html", plan_file))
    assert "input file" in one_error(invoke("simulate", "metrics.json", "--out", "."))
    assert plan_file.read_bytes() == before


def test_a_colliding_plan_does_not_replace_a_collision_free_one_unless_forced(tmp_path, plan_file):
    data = bridge_data()
    # the optimum is the straight line through the tower; theta-pso, unseeded, has no corridor to fall back to
    data["planner"] = {"weights": {"violation": 0.0}, "algorithm": "theta-pso"}
    site = write(tmp_path / "site.yaml", data)
    before = plan_file.read_bytes()
    r = invoke("plan", site, "--out", plan_file, "--particles", "30", "--iterations", "40")
    assert r.exit_code == 3
    line = r.stderr.strip().splitlines()[-1]
    assert plan_file.read_bytes() == before and "is kept (--force replaces it)" in line
    beside = tmp_path / "plan.infeasible.json"
    assert json.loads(beside.read_text())["feasible"] is False and str(beside) in line
    r = invoke("plan", site, "--out", plan_file, "--particles", "30", "--iterations", "40", "--force")
    assert r.exit_code == 3 and json.loads(plan_file.read_text())["feasible"] is False


# --- 6, 7, 8. names, geodetic bounds, unwritable outputs ----------------------------------------------------------


def test_a_long_name_and_an_absurd_origin_altitude_are_refused_at_load(tmp_path):
    data = bridge_data()
    data["name"] = "n" * 300
    assert "name: is 300 bytes long" in one_error(invoke("validate", write(tmp_path / "a.yaml", data)))
    data = bridge_data()
    data["origin"]["alt"] = 1.0e308
    assert "origin.alt" in one_error(invoke("validate", write(tmp_path / "b.yaml", data)))


def test_unwritable_outputs_are_refused_before_any_work(tmp_path, plan_file):
    for args in (["export", plan_file, "--out", "/proc/x"], ["show", plan_file, "--out", "/proc/x"],
                 ["show", plan_file, "--html", "/proc/x/v.html"], ["simulate", plan_file, "--out", "/proc/x"],
                 ["plan", "--out", "/proc/x.json", *FAST]):
        assert "/proc/x" in one_error(invoke(*args))
    (tmp_path / "f").touch()
    assert "expected a folder" in one_error(invoke("simulate", plan_file, "--out", tmp_path / "f"))


def test_a_name_that_is_a_path_stays_in_the_output_folder(tmp_path):
    data = bridge_data()
    data["name"] = "../../escaped"
    made = plan(parse_scenario(data), particles=4, iterations=2)
    written = invoke("show", made.write(tmp_path / "p.json"), "--out", tmp_path / "figs")
    assert written.exit_code in (0, 3) and not list(tmp_path.parent.glob("escaped*"))
    assert {p.parent for p in (tmp_path / "figs").iterdir()} == {tmp_path / "figs"}


# --- 9, 10, 18. bounded work: refused with the number and the option, announced, reported -------------------------


def test_simulation_options_that_cannot_work_are_refused(plan_file, tmp_path):
    assert "--rate" in one_error(invoke("simulate", plan_file, "--out", tmp_path / "s", "--rate", "1e9"))
    assert "--wind" in one_error(invoke("simulate", plan_file, "--out", tmp_path / "s", "--wind", "1e6,0,0"))
    assert not (tmp_path / "s").exists()


def test_a_total_link_loss_is_simulated_not_an_index_error():
    import numpy as np

    from thetaplan.simulate.link import LinkParams, schedule

    link = schedule(LinkParams(loss=1.0), 3, 200, 0.005, np.random.default_rng(0))
    off_diagonal = ~np.eye(3, dtype=bool)
    assert link.delivered == 0 and np.all(link.latest[:, off_diagonal] == -1)


def test_a_simulation_of_a_continent_sized_site_is_refused_by_its_memory(tmp_path):
    data = bridge_data()
    data["bounds"]["x"] = [0, 1.0e7]
    data["target"][0] = 9.9e6
    made = plan(parse_scenario(data), particles=4, iterations=2)
    line = one_error(invoke("simulate", made.write(tmp_path / "p.json"), "--out", tmp_path / "s"))
    assert "GiB of memory" in line and "--max-memory" in line and "--rate" in line


def test_a_plan_too_large_for_memory_is_refused_and_a_long_one_announced(tmp_path, monkeypatch):
    line = one_error(invoke("plan", "--particles", "100000", "--waypoints", "1000", "--out", tmp_path / "p.json"))
    assert "GiB of memory" in line and "--particles" in line and "--max-memory" in line

    def interrupted(*args, **kwargs):
        raise KeyboardInterrupt

    monkeypatch.setattr("thetaplan.planner.plan", interrupted)
    r = invoke("plan", "--waypoints", "100", "--particles", "5000", "--out", tmp_path / "p.json")
    assert r.exit_code == 130 and "estimate: the plan will take about" in r.stderr
    assert r.stderr.strip().splitlines()[-1].startswith("error: interrupted: kept every file as it was")


def test_progress_lines_without_a_terminal(tmp_path, monkeypatch):
    monkeypatch.setattr("thetaplan.cli.PROGRESS_LINE_S", 0.0)
    r = invoke("plan", "--out", tmp_path / "p.json", *FAST)
    assert r.exit_code in (0, 3)
    assert "planning: graph+theta-pso+cma-polish 1/2 J=" in r.stderr and "planning: graph+theta-pso+cma-polish 2/2 J=" in r.stderr
    quiet = invoke("plan", "--out", tmp_path / "q.json", "--quiet", *FAST)
    assert quiet.exit_code in (0, 3) and "planning:" not in quiet.stderr  # --quiet: no summary, no progress


# --- 12, 17. parsers: bounded YAML, duplicate keys ----------------------------------------------------------------


def test_a_huge_yaml_list_is_refused_before_it_is_built(tmp_path, monkeypatch):
    monkeypatch.setattr(readers, "MAX_VALUES", 1000)
    built = []
    monkeypatch.setattr(readers.yaml, "load", lambda *a, **k: built.append(1))
    site = tmp_path / "big.yaml"
    site.write_text("name: x\nflow: [" + ",".join(["1"] * 5000) + "]\n")
    assert "holds more than 1,000 values" in one_error(invoke("validate", site)) and not built


def test_a_large_json_file_gets_no_hint_about_yaml_aliases(tmp_path, monkeypatch):
    monkeypatch.setattr(readers, "MAX_VALUES", 1000)
    site = tmp_path / "big.json"
    site.write_text(json.dumps({"name": "x", "flow": [1] * 5000}))
    line = one_error(invoke("validate", site))
    assert "holds more than 1,000 values" in line and "alias" not in line


def test_duplicate_keys_are_refused_naming_the_key_and_both_lines(tmp_path):
    text = (Path(embedded_scenario_path())).read_text()
    first = next(i for i, line in enumerate(text.splitlines(), 1) if line.startswith("start:"))
    site = tmp_path / "site.yaml"
    site.write_text(text + "start: [40, 8, 30]\n")
    last = len(site.read_text().splitlines())
    assert f"line {last}: key 'start' given twice (lines {first} and {last})" in one_error(invoke("validate", site))
    data = bridge_data()
    body = json.dumps(data, indent=1).replace('"radius": 6,', '"radius": 6,\n "radius": 7,', 1)
    (tmp_path / "site.json").write_text(body)
    lines = body.splitlines()
    a = next(i for i, line in enumerate(lines, 1) if '"radius": 6' in line)
    assert f"key 'radius' given twice (lines {a} and {a + 1})" in one_error(invoke("validate", tmp_path / "site.json"))
    flow = tmp_path / "flow.yaml"
    flow.write_text(text + "extra: {x: [0, 1], x: [0, 2]}\n")
    assert "key 'x' given twice" in one_error(invoke("validate", flow))


def test_yaml_merge_keys_still_override():
    assert yaml.load("a: &a {x: 1}\nb:\n  <<: *a\n  x: 2\n", Loader=readers._YamlLoader)["b"] == {"x": 2}


# --- 13, 14, 16. trust in files the user can edit, and concurrency ------------------------------------------------


def test_a_plan_whose_site_was_edited_is_caught(tmp_path, plan_file, feasible_plan):
    data = json.loads(plan_file.read_text())
    assert data["site_sha256"] == site_digest(feasible_plan.scenario)
    data["site"]["obstacles"] = data["site"]["obstacles"][:1]  # the obstacles "removed" from the embedded site
    edited = tmp_path / "edited.json"
    edited.write_text(json.dumps(data))
    assert "site_sha256" in one_error(invoke("export", edited, "--out", tmp_path / "m"))
    del data["site_sha256"]  # and the digest removed too: only the real site can tell
    edited.write_text(json.dumps(data))
    site = write(tmp_path / "bridge.yaml", bridge_data())
    line = one_error(invoke("export", edited, "--scenario", site, "--out", tmp_path / "m"))
    assert "site.obstacles: differs" in line and not (tmp_path / "m").exists()
    r = invoke("validate", "--plan", plan_file)
    assert r.exit_code == 0 and "against the site stored in the plan file only" in r.stdout
    r = invoke("export", plan_file, "--scenario", site, "--out", tmp_path / "m", "--format", "csv")
    assert r.exit_code == 0 and "note:" not in r.stderr


COMPARE = ["--algorithms", "pso", "--runs", "2", "--particles", "4", "--iterations", "3", "--workers", "1"]


def test_markup_in_a_compare_folder_is_shown_literally(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    r = invoke("compare", "--out", "[/]c", *COMPARE)
    assert r.exit_code == 0 and "MarkupError" not in r.output and "[/]c/summary.json" in r.stdout


def test_resume_refuses_an_edited_run_record(tmp_path):
    out = tmp_path / "c"
    assert invoke("compare", "--out", out, *COMPARE).exit_code == 0
    run = sorted((out / "runs").glob("*.json"))[0]
    data = json.loads(run.read_text())
    data["record"]["cost"] = data["record"]["history"][-1] = -1000.0
    run.write_text(json.dumps(data))
    line = one_error(invoke("compare", "--out", out, "--resume", *COMPARE))
    assert str(run) in line and "does not verify" in line


def test_a_second_compare_into_the_same_folder_is_refused_while_the_first_runs(tmp_path):
    import fcntl

    out = tmp_path / "c"
    out.mkdir()
    with open(out / ".lock", "w") as held:  # what the first compare holds while it runs
        fcntl.flock(held, fcntl.LOCK_EX)
        assert "in use by another thetaplan compare" in one_error(invoke("compare", "--out", out, *COMPARE))
    assert invoke("compare", "--out", out, *COMPARE).exit_code == 0


# --- issue 12 item 7: minimum populations, the DE thread ----------------------------------------------------------


@pytest.mark.parametrize(("args", "word"), [
    (["--particles", "3"], "graph+theta-pso+cma-polish needs at least 4 particles (got 3)"),
    (["--algorithm", "cma-es", "--particles", "1"], "cma-es needs at least 2 particles (got 1)"),
    (["--algorithm", "de", "--particles", "4"], "de needs at least 5 particles (got 4)"),
])
def test_every_algorithms_minimum_population_is_checked_up_front(tmp_path, args, word):
    line = one_error(invoke("plan", *args, "--out", tmp_path / "p.json"))
    assert line == f"error: --particles: {word}" and not (tmp_path / "p.json").exists()


def test_compare_checks_the_minimum_population_before_anything_is_written(tmp_path):
    line = one_error(invoke("compare", "--algorithms", "pso,de", "--particles", "4", "--out", tmp_path / "c"))
    assert line == "error: --particles: de needs at least 5 particles (got 4)" and not (tmp_path / "c").exists()


def test_a_scenario_with_too_few_particles_fails_validate_and_plan(tmp_path):
    data = bridge_data()
    data["planner"] = {"particles": 3}
    site = write(tmp_path / "site.yaml", data)
    for command in ("validate", "plan"):
        assert one_error(invoke(command, site)) == (
            f"error: {site}: planner.particles: graph+theta-pso+cma-polish needs at least 4 particles (got 3)")
    data["planner"] = {"algorithm": ""}
    assert "planner.algorithm: unknown algorithm ''" in one_error(invoke("validate", write(site, data)))


def test_a_solver_that_fails_in_its_thread_raises_in_the_caller():
    import threading

    from thetaplan.optimizers.peers import CallbackBridge

    def solve(objective):
        raise ValueError("the population supplied needs to have shape (S, len(x)), where S > 4")

    outcome = []
    worker = threading.Thread(target=lambda: outcome.append(pytest.raises(ValueError, CallbackBridge, solve)),
                              daemon=True)
    worker.start()
    worker.join(timeout=10)
    assert outcome, "CallbackBridge waited forever for a solver that had failed"


# --- Lesser -------------------------------------------------------------------------------------------------------


def test_lesser_messages(tmp_path, plan_file):
    assert one_error(invoke("export", plan_file, "--speed", "nan")) == (
        "error: --speed: must be a finite number in [0.1, 30] m/s (got nan)")
    data = bridge_data()
    for o in data["obstacles"]:
        o["height"] = 1.0  # nothing at the flight's altitudes: the certificate's clearance is infinite
    r = invoke("plan", write(tmp_path / "low.yaml", data), "--out", tmp_path / "p.json", *FAST)
    assert "inf m" not in r.stdout and "no obstacle at the altitudes flown" in r.stdout


# --- siblings in the map files and DEMs of issue 13 ---------------------------------------------------------------


def test_a_map_file_with_a_duplicate_key_and_a_dem_that_is_a_fifo_are_refused(tmp_path):
    geojson = tmp_path / "b.geojson"
    geojson.write_text('{"type": "FeatureCollection",\n "type": "FeatureCollection", "features": []}\n')
    data = bridge_data()
    data["obstacles_from"] = [{"file": str(geojson), "top": 20.0}]
    line = one_error(invoke("validate", write(tmp_path / "a.yaml", data)))
    assert "key 'type' given twice (lines 1 and 2)" in line
    data = bridge_data()
    data["terrain"] = {"dem": str(_fifo(tmp_path / "dem.tif"))}
    assert "is not a regular file" in one_error(invoke("validate", write(tmp_path / "b.yaml", data)))
