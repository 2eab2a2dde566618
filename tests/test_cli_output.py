"""The command line's habits: --version, -h, --quiet/--json, --flag/--no-flag, init, tables at 80 columns."""

import json
import re
import tomllib
from pathlib import Path

import pytest
from typer.testing import CliRunner

import thetaplan
from thetaplan import PlannerSettings
from thetaplan.cli import app
from thetaplan.site.load import load_scenario
from test_cli import bridge_graph_evaluations

runner = CliRunner()
COMMANDS = ["plan", "init", "export", "show", "simulate", "compare", "validate"]
TINY = ["--particles", "10", "--iterations", "10", "--seed", "1"]


def invoke(args, **env):
    return runner.invoke(app, args, env={"COLUMNS": "80", **env})


def test_version():
    r = invoke(["--version"])
    assert r.exit_code == 0 and r.stdout.strip() == f"thetaplan {thetaplan.__version__}"
    pyproject = tomllib.loads((Path(__file__).resolve().parents[1] / "pyproject.toml").read_text(encoding="utf-8"))
    assert thetaplan.__version__ == pyproject["project"]["version"]  # thetaplan.version repeats pyproject's


@pytest.mark.parametrize("command", COMMANDS)
def test_every_command_has_dash_h_and_a_help_text_without_internal_references(command):
    short, long = invoke([command, "-h"]), invoke([command, "--help"])
    assert short.exit_code == 0 and short.stdout == long.stdout
    assert "Usage:" in short.stdout
    internal = re.compile(r"\beqs?\.|\bequation|issue|docs/|\.py\b|thetaplan\.\w|\bJ[123]\b", re.IGNORECASE)
    assert not internal.search(short.stdout), internal.search(short.stdout)


def test_root_help_has_dash_h():
    assert invoke(["-h"]).exit_code == 0 and "init" in invoke(["-h"]).stdout


@pytest.mark.parametrize("command,flag", [("export", "force"), ("compare", "force"), ("compare", "resume"),
                                          ("init", "force"), ("plan", "quiet"), ("plan", "json")])
def test_boolean_flags_come_in_pairs(command, flag):
    assert f"--no-{flag}" in invoke([command, "--help"]).stdout


def test_plan_json_is_the_only_stdout_and_matches_the_plan_file(tmp_path):
    out = tmp_path / "plan.json"
    r = invoke(["plan", *TINY, "--out", str(out), "--json"])
    summary = json.loads(r.stdout)  # nothing else on stdout
    written = json.loads(out.read_text())
    assert r.exit_code == (0 if written["feasible"] else 3)
    assert summary["command"] == "plan" and summary["written"] == str(out)
    assert summary["cost"] == pytest.approx(written["cost"]) and summary["feasible"] == written["feasible"]
    assert summary["evaluations"] == 100 + bridge_graph_evaluations() and summary["iterations"] == 10


def test_plan_quiet_prints_nothing_on_stdout(tmp_path):
    r = invoke(["plan", *TINY, "--out", str(tmp_path / "p.json"), "--quiet"])
    assert r.stdout == "" and (tmp_path / "p.json").exists()


def test_validate_json_and_quiet(tmp_path):
    r = invoke(["validate", "--json"])
    assert r.exit_code == 0
    summary = json.loads(r.stdout)
    assert summary == {"command": "validate", "source": "embedded bridge scenario", "scenario": "bridge",
                       "violation_model": "union", "certain": 0, "findings": []}
    assert invoke(["validate", "-q"]).stdout == ""


def test_validate_json_of_a_plan(tmp_path):
    plan = tmp_path / "p.json"
    invoke(["plan", "--particles", "30", "--iterations", "60", "--out", str(plan), "-q"])
    r = invoke(["validate", "--plan", str(plan), "--json"])
    summary = json.loads(r.stdout)
    assert r.exit_code == (0 if summary["feasible"] else 3)
    assert summary["plan"] == str(plan) and summary["plan_scenario"] == "bridge" and summary["clearance"] > 0


def test_compare_json(tmp_path):
    r = invoke(["compare", "--runs", "2", "--particles", "10", "--iterations", "10", "--workers", "1",
                "--algorithms", "pso", "--out", str(tmp_path / "c"), "--json"])
    assert r.exit_code == 0, r.output
    summary = json.loads(r.stdout)
    stored = json.loads((tmp_path / "c" / "summary.json").read_text())
    assert summary["command"] == "compare" and summary["algorithms"] == stored["algorithms"]
    assert str(tmp_path / "c" / "summary.json") in summary["written"]


# --- init ---


def test_init_writes_a_commented_template_that_loads_and_plans(tmp_path):
    r = invoke(["init", str(tmp_path)])
    site = tmp_path / "site.yaml"
    assert r.exit_code == 0 and r.stdout.strip() == str(site)
    text = site.read_text()
    assert text.count("\n#") >= 10  # comments explain the keys
    for key in ("name", "origin", "axes", "bounds", "start", "altitude", "formation", "obstacles", "planner"):
        assert re.search(rf"^# .*\n{key}:", text, re.MULTILINE), f"{key} has no comment above it"
    scenario = load_scenario(site)
    assert scenario.model_dump(exclude={"planner"}) == load_scenario().model_dump(exclude={"planner"})
    # the planner section shows the defaults: planning the template is planning the bridge
    assert PlannerSettings.resolve(scenario) == PlannerSettings.resolve(load_scenario())
    planned = invoke(["plan", str(site), *TINY, "--out", str(tmp_path / "p.json"), "--json"])
    assert json.loads(planned.stdout)["scenario"] == "bridge"


def test_init_refuses_to_overwrite_without_force(tmp_path):
    site = tmp_path / "site.yaml"
    site.write_text("mine\n")
    r = invoke(["init", str(tmp_path)])
    assert r.exit_code == 2 and "already exists" in r.stderr and "--force" in r.stderr
    assert r.stderr.strip().count("\n") == 0 and site.read_text() == "mine\n"
    assert invoke(["init", str(tmp_path), "--force"]).exit_code == 0
    assert load_scenario(site).name == "bridge"


# --- tables at 80 columns, piped ---


def _assert_fits(text: str, long_path: str, width: int = 80) -> None:
    """No cut numbers, and no line wider than ``width`` but those naming a (long, temporary) path."""
    assert "…" not in text, text
    assert max(len(line) for line in text.splitlines() if long_path not in line) <= width, text


def test_plan_summary_fits_80_columns_when_piped(tmp_path):
    r = invoke(["plan", *TINY, "--restarts", "3", "--out", str(tmp_path / "p.json")])
    _assert_fits(r.stdout, str(tmp_path))
    cost = json.loads((tmp_path / "p.json").read_text())["cost"]["total"]
    assert f"{cost:.3f}" in r.stdout


def test_compare_tables_fit_80_columns_and_keep_every_number(tmp_path):
    r = invoke(["compare", "--runs", "2", "--particles", "10", "--iterations", "10", "--workers", "1",
                "--algorithms", "theta-pso-paper,pso", "--out", str(tmp_path / "c")])
    assert r.exit_code == 0, r.output
    _assert_fits(r.stdout, str(tmp_path))
    summary = json.loads((tmp_path / "c" / "summary.json").read_text())
    for a in summary["algorithms"].values():
        for key in ("min", "median", "max"):
            assert f"{a['cost'][key]:.2f}" in r.stdout
    assert "theta-pso-paper" in r.stdout


@pytest.mark.parametrize("columns", ["80", "60"])
def test_numeric_tables_fold_rather_than_cut(columns):
    from io import StringIO

    from rich.console import Console

    from thetaplan.cli_output import numeric_table

    table = numeric_table("t", ["algorithm", "a long header", "another long header", "yet another", "and one more",
                                "six", "seven"])
    table.add_row("theta-pso-paper", *["114.046139"] * 6)
    buffer = StringIO()
    Console(file=buffer, width=int(columns)).print(table)
    assert "…" not in buffer.getvalue()
    assert max(len(line) for line in buffer.getvalue().splitlines()) <= int(columns)
