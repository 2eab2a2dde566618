"""Outputs appear whole or not at all, and an output path that cannot work is refused before any planning."""

from __future__ import annotations

import errno
import os
from pathlib import Path

import pytest
from typer.testing import CliRunner

from thetaplan import atomic
from thetaplan.atomic import check_target as check_writable, write_atomic, write_text_atomic
from thetaplan.cli import app
from thetaplan.errors import InputError

runner = CliRunner()


def _half_then_fail(tmp: Path) -> None:
    tmp.write_text('{"format": "thetaplan-plan/1", "centroid": [[')
    raise OSError(errno.ENOSPC, "No space left on device")


def test_a_failing_write_leaves_no_file_and_no_temporary(tmp_path: Path):
    with pytest.raises(OSError):
        write_atomic(tmp_path / "plan.json", _half_then_fail)
    assert os.listdir(tmp_path) == []


def test_a_failing_write_keeps_the_previous_file_whole(tmp_path: Path):
    target = write_text_atomic(tmp_path / "plan.json", "old and whole\n")
    with pytest.raises(OSError):
        write_atomic(target, _half_then_fail)
    assert target.read_text() == "old and whole\n"
    assert os.listdir(tmp_path) == ["plan.json"]


def test_an_interrupted_write_leaves_no_temporary(tmp_path: Path):
    def interrupted(tmp: Path) -> None:
        tmp.write_text("partial")
        raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        write_atomic(tmp_path / "plan.json", interrupted)
    assert os.listdir(tmp_path) == []


def test_plan_whose_write_fails_exits_1_and_leaves_nothing(tmp_path: Path, monkeypatch: pytest.MonkeyPatch):
    def no_space(src, dst):
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(atomic.os, "replace", no_space)
    out = tmp_path / "plan.json"
    result = runner.invoke(app, ["plan", "-o", str(out), "--particles", "4", "--iterations", "2"])
    assert result.exit_code == 1
    assert result.stderr.strip().splitlines() == [f"error: {out}: cannot write the plan: No space left on device"]
    assert os.listdir(tmp_path) == []


def test_plan_writes_only_through_the_atomic_writer(tmp_path: Path, monkeypatch: pytest.MonkeyPatch):
    written = []
    real = atomic.write_atomic
    monkeypatch.setattr(atomic, "write_atomic", lambda path, fn: written.append(Path(path)) or real(path, fn))
    out = tmp_path / "plan.json"
    result = runner.invoke(app, ["plan", "-o", str(out), "--particles", "4", "--iterations", "2"])
    assert result.exit_code in (0, 3)
    assert written == [out] and os.listdir(tmp_path) == ["plan.json"]


def test_check_writable_refuses_what_cannot_work(tmp_path: Path):
    (tmp_path / "file").write_text("x")
    with pytest.raises(InputError, match="not a folder"):
        check_writable(tmp_path / "file" / "sub" / "plan.json")
    with pytest.raises(InputError, match="directory"):
        check_writable(tmp_path)
    with pytest.raises(InputError, match="input file"):
        check_writable(tmp_path / "." / "file", inputs=(tmp_path / "file",))
    check_writable(tmp_path / "new" / "folder" / "plan.json")  # folders are created on writing
