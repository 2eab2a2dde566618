"""Every command README.md shows runs: its two copy-paste commands are the ones CI runs (.ci/run), and the tour's
commands run in order in a fresh folder, as a user would type them, with a small optimiser budget added to `plan`
(the budget changes the numbers, not whether the commands work; the README's numbers come from
benchmarks/readme_numbers.py)."""

from __future__ import annotations

import re
import shlex
from pathlib import Path

import pytest
from typer.testing import CliRunner

from thetaplan.cli import app

ROOT = Path(__file__).resolve().parent.parent
SMALL_BUDGET = ["--particles", "12", "--iterations", "10"]


def code_blocks() -> list[list[str]]:
    """The lines of every ```bash block of the README, in order."""
    text = (ROOT / "README.md").read_text(encoding="utf-8")
    return [block.strip().splitlines() for block in re.findall(r"```bash\n(.*?)```", text, re.S)]


def test_the_two_commands_are_the_ones_ci_runs():
    blocks = code_blocks()
    install, tests = blocks[0], blocks[1]
    assert len(install) == 1 and len(tests) == 1
    ci = (ROOT / ".ci" / "run").read_text(encoding="utf-8").splitlines()
    assert install[0] in ci and tests[0] in ci
    assert install[0].endswith("&& .venv/bin/thetaplan plan")


def tour() -> list[list[str]]:
    """Every ``thetaplan`` command of the README: the one of the install command, then the tour's."""
    blocks = code_blocks()
    first = blocks[0][0].rsplit("&& ", 1)[1].replace(".venv/bin/", "")
    commands = [first] + [line for block in blocks[2:] for line in block]
    assert all(c.startswith("thetaplan ") for c in commands), commands
    return [shlex.split(c)[1:] for c in commands]


def test_the_tour_shows_init_validate_plan_export_show_simulate():
    assert [args[0] for args in tour()] == ["plan", "init", "validate", "plan", "export", "show", "simulate"]


def test_every_command_of_the_readme_runs(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    runner = CliRunner()
    for args in tour():
        budget = SMALL_BUDGET if args[0] == "plan" else []
        result = runner.invoke(app, [*args, *budget], env={"COLUMNS": "80"})
        assert result.exit_code == 0, f"thetaplan {' '.join(args)}: {result.output}"
    for written in ("site.yaml", "plan.json", "plan.html", "flight/metrics.json"):
        assert (tmp_path / written).exists(), written
    assert len(list((tmp_path / "mission").glob("*.plan"))) == 3 and len(list((tmp_path / "figures").glob("*.png"))) == 4


@pytest.mark.parametrize("word", ["issue", "round", "#"])
def test_the_readme_has_no_history_or_issue_numbers(word):
    text = (ROOT / "README.md").read_text(encoding="utf-8")
    prose = re.sub(r"```.*?```", "", text, flags=re.S)
    if word == "#":
        assert not re.search(r"#\d", prose)
    else:
        assert not re.search(rf"\b{word}\b", prose, re.I)
