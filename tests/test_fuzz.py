"""Fuzz the scenario loader and the plan reader: any mutation of a valid file gives a scenario or an InputError.

Mutations: deleted keys, values replaced by other types (NaN, huge numbers, text, lists, mappings), then the text
truncated, spliced with random bytes or cut. A longer run: ``THETAPLAN_FUZZ_EXAMPLES=3000 pytest tests/test_fuzz.py``
(see tests/README.md). An input that raises anything else is saved under tests/fuzz_corpus/ to be committed with
its fix; every file there is replayed on each run.
"""

from __future__ import annotations

import hashlib
import json
import os
import random
import signal
import stat
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from typer.testing import CliRunner

from badfiles import bridge_data, dumps
from thetaplan.cli import app
from thetaplan.diagnose import diagnose
from thetaplan.errors import InputError
from thetaplan.planner import PlannerSettings, plan, read_plan
from thetaplan.site.load import load_scenario

pytestmark = pytest.mark.filterwarnings("error::RuntimeWarning")  # an overflow warning is a bug too

CORPUS = Path(__file__).parent / "fuzz_corpus"
EXAMPLES = int(os.environ.get("THETAPLAN_FUZZ_EXAMPLES", "60"))
FUZZ = settings(max_examples=EXAMPLES, deadline=None, database=None,
                suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])
WORK = Path(tempfile.mkdtemp(prefix="thetaplan-fuzz-"))
PLAN = json.loads(json.dumps(plan(load_scenario(), particles=4, iterations=2, seed=0).to_dict()))


def check_scenario(path: Path) -> None:
    """Load, resolve settings and diagnose: only success or InputError is allowed."""
    try:
        scenario = load_scenario(path)
        diagnose(scenario, PlannerSettings.resolve(scenario))
    except InputError:
        pass


def check_plan(path: Path) -> None:
    try:
        read_plan(path)
    except InputError:
        pass


def paths_in(data: Any, prefix: tuple = ()) -> list[tuple]:
    """Every key path into nested dicts and lists."""
    out = []
    items = data.items() if isinstance(data, dict) else enumerate(data) if isinstance(data, list) else []
    for key, value in items:
        out.append((*prefix, key))
        out.extend(paths_in(value, (*prefix, key)))
    return out


numbers = st.one_of(st.floats(-50, 250), st.integers(-5, 150), st.sampled_from([0, 0.0, 1e-9, 1e12, -1e12]))
values = st.one_of(
    numbers, numbers, numbers,  # plausible numbers get past the type checks and reach the geometry and diagnosis
    st.none(), st.booleans(), st.integers(-10**30, 10**30), st.sampled_from([0, -1, 1, 10**6, 2**63]),
    st.floats(allow_nan=True, allow_infinity=True), st.text(max_size=12),
    st.lists(st.floats(-1e3, 1e3), max_size=5), st.lists(st.integers(-5, 200), min_size=3, max_size=3),
    st.dictionaries(st.text(max_size=6), st.integers(), max_size=3),
)


def numeric_paths(data: Any) -> list[tuple]:
    return [p for p in paths_in(data) if isinstance(_get(data, p), (int, float)) and not isinstance(_get(data, p), bool)]


def _get(data: Any, path: tuple) -> Any:
    for p in path:
        data = data[p]
    return data


@st.composite
def mutated_data(draw, base: dict) -> Any:
    """``base`` with 1-3 random changes: mostly a number changed (so that the geometry and diagnosis are
    reached), else a value of another type, or a deleted key."""
    data = json.loads(json.dumps(base))
    for _ in range(draw(st.integers(1, 3))):
        kind = draw(st.sampled_from(["number", "number", "number", "value", "delete"]))
        paths = numeric_paths(data) if kind == "number" else paths_in(data)
        if not paths:
            break
        *parents, last = draw(st.sampled_from(paths))
        holder = _get(data, tuple(parents))
        if kind == "delete" and isinstance(holder, dict):
            del holder[last]
        else:
            holder[last] = draw(numbers if kind == "number" else values)
    return data


@st.composite
def mutated_text(draw, text: str) -> bytes:
    """``text`` as bytes, then truncated, spliced with random bytes, or cut in the middle (or left alone)."""
    raw = text.encode()
    kind = draw(st.sampled_from(["keep", "keep", "keep", "truncate", "splice", "cut"]))
    if kind == "truncate":
        raw = raw[: draw(st.integers(0, len(raw)))]
    elif kind == "splice":
        at = draw(st.integers(0, len(raw)))
        raw = raw[:at] + draw(st.binary(min_size=1, max_size=8)) + raw[at:]
    elif kind == "cut":
        a = draw(st.integers(0, len(raw)))
        raw = raw[:a] + raw[a + draw(st.integers(1, 40)):]
    return raw


def serialise(data: Any, suffix: str) -> str:
    try:
        return dumps(data, suffix)
    except (TypeError, ValueError):  # TOML has no null; fall back to YAML text in a .toml file: still a test
        return dumps(data, ".yaml")


def run_saving(check, raw: bytes, suffix: str) -> None:
    """Run ``check`` on ``raw`` written to a file; on an unexpected exception keep the input in the corpus."""
    path = WORK / f"input{suffix}"
    path.write_bytes(raw)
    try:
        check(path)
    except Exception:
        CORPUS.mkdir(exist_ok=True)
        kind = "plan" if check is check_plan else "scenario"
        (CORPUS / f"{kind}-{hashlib.sha1(raw).hexdigest()[:10]}{suffix}").write_bytes(raw)
        raise


@FUZZ
@given(st.sampled_from([".yaml", ".json", ".toml"]), st.data())
def test_fuzz_scenario_loader(suffix, data):
    scenario = data.draw(mutated_data(bridge_data())) if data.draw(st.booleans()) else bridge_data()
    run_saving(check_scenario, data.draw(mutated_text(serialise(scenario, suffix))), suffix)


@FUZZ
@given(st.data())
def test_fuzz_plan_reader(data):
    text = json.dumps(data.draw(mutated_data(PLAN)))
    run_saving(check_plan, data.draw(mutated_text(text)), ".json")


@pytest.mark.parametrize("path", sorted(CORPUS.glob("*")), ids=lambda p: p.name)
def test_corpus_input_is_handled(path: Path):
    (check_plan if path.name.startswith("plan") else check_scenario)(path)


runner = CliRunner()


@settings(FUZZ, max_examples=max(10, EXAMPLES // 3))
@given(st.sampled_from([".yaml", ".json", ".toml"]), st.data())
def test_fuzz_validate_command_answers_in_one_line(suffix, data):
    """Through the CLI: exit 0 or 2, never an exception, and exactly one error line with exit 2."""
    raw = data.draw(mutated_text(serialise(data.draw(mutated_data(bridge_data())), suffix)))
    path = WORK / f"cli{suffix}"
    path.write_bytes(raw)
    result = runner.invoke(app, ["validate", str(path)])
    assert result.exception is None or isinstance(result.exception, SystemExit), repr(result.exception)
    assert result.exit_code in (0, 2)
    if result.exit_code == 2:
        assert [line for line in result.stderr.splitlines() if line.startswith("error:")] == result.stderr.splitlines()[-1:]
        assert len(result.stderr.strip().splitlines()) == 1


# --- hostile text, special files and signals (issue 17) -----------------------------------------------------------

HOSTILE = ["[/]", "[link=file:///etc/passwd]x[/link]", "[bold red]", "\x1b[2J", "\x1b]0;T\x07", "\x1b[31m", "\u202e",
           "\x00", "\r", "\n", "\t", ":smile:", "$\\frac{$", "%s%n", "{0}", "\\", "<b>x</b>", "../", "é€😀"]
hostile_text = st.lists(st.sampled_from(HOSTILE) | st.text(max_size=3), min_size=1, max_size=4).map("".join)
RAW_CONTROL = {chr(c) for c in range(32) if chr(c) != "\n"} | {"\x7f", "\u202e"}


def string_paths(data: Any) -> list[tuple]:
    return [p for p in paths_in(data) if isinstance(_get(data, p), str)]


def assert_literal_answer(result, codes=(0, 2)) -> None:
    """No exception, an allowed exit status, one error line for a refusal, and no raw control character shown."""
    assert result.exception is None or isinstance(result.exception, SystemExit), repr(result.exception)
    assert result.exit_code in codes, result.output
    assert not RAW_CONTROL & set(result.output), repr(result.output)
    if result.exit_code == 2:
        assert len(result.stderr.strip().splitlines()) == 1, result.stderr


@settings(FUZZ, max_examples=max(10, EXAMPLES // 3))
@given(st.sampled_from([".yaml", ".json"]), st.data())
def test_fuzz_hostile_text_in_every_string_field_and_key(suffix, data):
    """Markup, terminal escapes, bidi overrides and mathtext in any string value, or as a key, reach the user as
    text: validate answers 0 or 2 in one line and never prints a raw control character."""
    scenario = bridge_data()
    text = data.draw(hostile_text)
    if data.draw(st.booleans()):
        *parents, last = data.draw(st.sampled_from(string_paths(scenario)))
        _get(scenario, tuple(parents))[last] = text
    else:
        holder = _get(scenario, data.draw(st.sampled_from([(), ("formation",), ("obstacles", 0), ("altitude",)])))
        holder[text] = 1
    path = WORK / f"hostile{suffix}"
    path.write_text(dumps(scenario, suffix), encoding="utf-8", errors="surrogatepass")
    assert_literal_answer(runner.invoke(app, ["validate", str(path)]))


PLAN_FILE = WORK / "plan.json"
PLAN_FILE.write_text(json.dumps(PLAN))


@settings(FUZZ, max_examples=max(8, EXAMPLES // 6))
@given(st.sampled_from(["plan", "export", "html"]), hostile_text.filter(lambda t: "\x00" not in t),
       st.sampled_from(["none", "none", "fifo", "folder"]))
def test_fuzz_hostile_and_special_output_paths(command, name, existing):
    """Any output name (markup, escapes, ``../``), possibly already a FIFO or a folder: the command writes or
    refuses in one line (exit 2), never replaces the FIFO, never prints a raw control character."""
    folder = Path(tempfile.mkdtemp(dir=WORK))
    target = folder / ("o" + name.replace("/", "_"))
    if existing == "fifo":
        os.mkfifo(target)
    elif existing == "folder":
        target.mkdir()
    args = {"plan": ["plan", "--out", str(target), "--particles", "4", "--iterations", "1"],
            "export": ["export", str(PLAN_FILE), "--out", str(target), "--format", "csv", "--force"],
            "html": ["show", str(PLAN_FILE), "--html", str(target)]}[command]
    assert_literal_answer(runner.invoke(app, args), (0, 2, 3))
    if existing == "fifo":
        assert stat.S_ISFIFO(os.stat(target).st_mode)


@pytest.mark.skipif(sys.platform != "linux", reason="POSIX signals")
def test_fuzz_signals_at_random_times(tmp_path):
    """SIGINT or SIGTERM at a random moment of a plan (loading, diagnosing, optimising): exit 130 and one line, or
    the plan finished first; never a traceback, and never a half-written file."""
    rng = random.Random(os.environ.get("THETAPLAN_FUZZ_SEED"))
    env = {**os.environ, "PYTHONPATH": str(Path(__file__).resolve().parents[1] / "src")}
    for _ in range(2):
        proc = subprocess.Popen(
            [sys.executable, "-m", "thetaplan", "plan", "--iterations", "100000", "--out", str(tmp_path / "p.json")],
            env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True,
            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
        time.sleep(rng.uniform(0.5, 3.0))  # before ~0.3 s the interpreter itself is starting: default actions apply
        proc.send_signal(rng.choice([signal.SIGINT, signal.SIGTERM]))
        _, err = proc.communicate(timeout=60)
        assert proc.returncode == 130, err
        assert err.strip().splitlines()[-1].startswith("error: interrupted"), err
        assert "Traceback" not in err and os.listdir(tmp_path) == []
