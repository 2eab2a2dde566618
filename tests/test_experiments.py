"""thetaplan.experiments: seeds, backends, resume and the ``compare`` command (statistics: test_report.py)."""

import json
import math
import sys

import numpy as np
import pytest
import yaml
from typer.testing import CliRunner

from thetaplan import plan
from thetaplan.cli import app
from thetaplan.errors import InputError
from thetaplan.experiments import CompareInterrupted, Dask, Experiment, InProcess, ProcessPool, run_compare
from thetaplan.report import without_timings

BUDGET = dict(particles=20, iterations=30)  # small and fast; pinned so no default can change what is compared
RUNS = 4
runner = CliRunner()


@pytest.fixture(scope="module")
def experiment(bridge):
    return Experiment.resolve(bridge, ["theta-pso+cma-polish", "pso"], RUNS, seed=7, **BUDGET)


@pytest.fixture(scope="module")
def baseline(experiment, tmp_path_factory):
    """An uninterrupted compare in this process: the reference every other way of running must reproduce."""
    return run_compare(experiment, tmp_path_factory.mktemp("baseline"), InProcess())


# --- seeds ---


def test_run_seeds_are_spawned_from_one_seed_sequence(experiment, bridge):
    specs = experiment.specs()
    assert [s.key for s in specs] == [(a, i) for a in ("theta-pso+cma-polish", "pso") for i in range(RUNS)]
    for j, name in enumerate(experiment.algorithms):
        for s in (s for s in specs if s.algorithm == name):
            documented = np.random.SeedSequence(7, spawn_key=(j, s.index)).generate_state(1, dtype=np.uint32)[0]
            assert s.settings.seed == int(documented)
    assert len({s.settings.seed for s in specs}) == len(specs)
    assert [s.settings.seed for s in experiment.specs()] == [s.settings.seed for s in specs]
    more = Experiment.resolve(bridge, ["theta-pso+cma-polish", "pso"], RUNS + 3, seed=7, **BUDGET).specs()
    assert {s.key: s.settings.seed for s in more if s.index < RUNS} == {s.key: s.settings.seed for s in specs}


def test_a_run_is_replayed_by_plan_with_its_recorded_seed(baseline, bridge):
    r = baseline.records[RUNS + 1]  # the second pso run
    replay = plan(bridge, algorithm=r.algorithm, seed=r.seed, **BUDGET)
    assert replay.cost["total"] == r.cost
    np.testing.assert_array_equal(replay.history, r.history)


# --- backends: the same seeds give the same summary ---


def test_process_pool_gives_the_same_summary_as_one_process(experiment, baseline, tmp_path):
    pooled = run_compare(experiment, tmp_path, ProcessPool(2))
    assert without_timings(pooled.summary) == without_timings(baseline.summary)
    assert json.loads((tmp_path / "summary.json").read_text())["algorithms"].keys() == {"theta-pso+cma-polish", "pso"}


def test_dask_local_gives_the_same_summary(baseline, tmp_path):
    pytest.importorskip("distributed", reason="Dask is an optional extra: pip install 'thetaplan[dask]'")
    args = ["compare", "--out", str(tmp_path), "--dask", "local", "--workers", "2", "--seed", "7", "--runs", str(RUNS),
            "--particles", str(BUDGET["particles"]), "--iterations", str(BUDGET["iterations"])]
    result = runner.invoke(app, args)
    assert result.exit_code == 0, result.output
    on_dask = json.loads((tmp_path / "summary.json").read_text())
    assert without_timings(on_dask) == without_timings(baseline.summary)


def test_timings_are_the_only_keys_ending_in_s(baseline):
    def keys(d):
        return [k for k, v in d.items() for k in [k, *(keys(v) if isinstance(v, dict) else [])]]

    timed = {k for k in keys(baseline.summary) if k.endswith("_s")}
    assert timed == {"median_elapsed_s"}


# --- the output folder: refusal, interruption, resume ---


def test_a_second_compare_into_the_same_folder_needs_force(experiment, tmp_path):
    run_compare(experiment, tmp_path, InProcess())
    with pytest.raises(InputError, match="--force"):
        run_compare(experiment, tmp_path, InProcess())
    assert run_compare(experiment, tmp_path, InProcess(), force=True).summary["runs"] == RUNS


def test_resume_after_an_interruption_gives_the_uninterrupted_summary(experiment, baseline, tmp_path):
    def stop_after_three(finished, total, record):
        if finished == 3:
            raise KeyboardInterrupt

    with pytest.raises(CompareInterrupted, match="3 of 8 runs kept"):
        run_compare(experiment, tmp_path, InProcess(), progress=stop_after_three)
    assert len(list((tmp_path / "runs").glob("*.json"))) == 3
    assert not (tmp_path / "summary.json").exists()
    done = []
    resumed = run_compare(experiment, tmp_path, InProcess(), resume=True, progress=lambda f, t, r: done.append(r))
    assert done[0] is None and len(done) == 1 + 5  # only the five missing runs were done
    assert without_timings(resumed.summary) == without_timings(baseline.summary)
    (tmp_path / "runs" / "pso-0002.json").unlink()  # a lost run is redone
    again = run_compare(experiment, tmp_path, InProcess(), resume=True)
    assert without_timings(again.summary) == without_timings(baseline.summary)


def test_resume_refuses_other_settings(experiment, bridge, tmp_path):
    run_compare(experiment, tmp_path, InProcess())
    other = Experiment.resolve(bridge, ["theta-pso+cma-polish", "pso"], RUNS, seed=7, particles=20, iterations=31)
    with pytest.raises(InputError, match=r"compare.json: settings.theta-pso\+cma-polish.iterations: the stored compare has 30, this command 31"):
        run_compare(other, tmp_path, InProcess(), resume=True)


def test_resume_may_add_runs_when_forced(experiment, bridge, baseline, tmp_path):
    run_compare(experiment, tmp_path, InProcess())
    more = Experiment.resolve(bridge, ["theta-pso+cma-polish", "pso"], RUNS + 1, seed=7, **BUDGET)
    with pytest.raises(InputError, match=r"compare.json: runs: the stored compare has 4, this command 5; .*--force"):
        run_compare(more, tmp_path, InProcess(), resume=True)
    done = []
    grown = run_compare(more, tmp_path, InProcess(), resume=True, force=True, progress=lambda f, t, r: done.append(r))
    assert len(done) == 1 + 2  # the four runs of each algorithm kept, one more each
    kept = [(r.key, r.seed, r.cost) for r in grown.records if r.index < RUNS]
    assert kept == [(r.key, r.seed, r.cost) for r in baseline.records]
    assert grown.summary["algorithms"]["pso"]["runs"] == RUNS + 1


def test_resume_with_force_redoes_the_runs_a_changed_setting_changes(experiment, bridge, tmp_path):
    run_compare(experiment, tmp_path, InProcess())
    other = Experiment.resolve(bridge, ["theta-pso+cma-polish", "pso"], RUNS, seed=7, particles=20, iterations=31)
    done = []
    redone = run_compare(other, tmp_path, InProcess(), resume=True, force=True, progress=lambda f, t, r: done.append(r))
    assert len(done) == 1 + 2 * RUNS and redone.summary["settings"]["pso"]["iterations"] == 31
    assert json.loads((tmp_path / "compare.json").read_text())["settings"]["pso"]["iterations"] == 31


def test_bad_experiments_are_input_errors(bridge):
    with pytest.raises(InputError, match=r"^algorithms: unknown algorithm 'cma' \(known: theta-pso\+cma-polish, "):
        Experiment.resolve(bridge, ["theta-pso+cma-polish", "cma"], 2)
    with pytest.raises(InputError, match="more than once"):
        Experiment.resolve(bridge, ["pso", "pso"], 2)
    with pytest.raises(InputError, match="^dask: "):
        Dask("localhost", None)


def test_dask_without_distributed_is_an_input_error_and_writes_nothing(experiment, monkeypatch, tmp_path):
    monkeypatch.setitem(sys.modules, "distributed", None)  # import distributed now raises ImportError
    with pytest.raises(InputError, match=r"^dask: Dask is not installed: pip install 'thetaplan\[dask\]'"):
        run_compare(experiment, tmp_path / "out", Dask("local", 1))
    assert not (tmp_path / "out").exists()


# --- the command line ---

SMALL = ["--runs", "2", "--particles", "10", "--iterations", "15", "--workers", "1"]


def test_cli_writes_all_outputs_and_refuses_to_overwrite(tmp_path):
    out = tmp_path / "cmp"
    result = runner.invoke(app, ["compare", "--out", str(out), *SMALL])
    assert result.exit_code == 0, result.output
    for name in ("summary.json", "runs.csv", "table2.md", "convergence.png", "histories.npz"):
        assert (out / name).stat().st_size > 0
        assert name in result.stdout
    assert len((out / "runs.csv").read_text().splitlines()) == 1 + 2 * 2
    assert (out / "convergence.png").read_bytes().startswith(b"\x89PNG")
    assert "| Algorithm | Min cost | Max cost | Iterations |" in (out / "table2.md").read_text()
    with np.load(out / "histories.npz") as h:
        assert h["pso"].shape == (2, 15) and h["theta-pso+cma-polish.seed"].shape == (2,)
    before = (out / "summary.json").read_bytes()
    again = runner.invoke(app, ["compare", "--out", str(out), *SMALL])
    assert again.exit_code == 2
    assert again.stderr.strip().count("\n") == 0 and "--force" in again.stderr
    assert (out / "summary.json").read_bytes() == before
    resumed = runner.invoke(app, ["compare", "--out", str(out), "--resume", *SMALL])
    assert resumed.exit_code == 0, resumed.output
    assert without_timings(json.loads((out / "summary.json").read_text())) == without_timings(json.loads(before))


def test_cli_resume_remembers_the_settings_and_refuses_a_change_unless_forced(tmp_path, bridge):
    out, site = tmp_path / "cmp", tmp_path / "site.yaml"
    site.write_text(yaml.safe_dump({**bridge.model_dump(mode="json"), "name": "other"}))
    first = runner.invoke(app, ["compare", str(site), "--out", str(out), "--algorithms", "pso", "--seed", "3", *SMALL])
    assert first.exit_code == 0, first.output
    before = without_timings(json.loads((out / "summary.json").read_text()))
    # no options at all: the scenario, algorithms, runs, seed and budget come from compare.json
    resumed = runner.invoke(app, ["compare", "--out", str(out), "--resume", "--workers", "1", "--json"])
    assert resumed.exit_code == 0, resumed.output
    summary = json.loads(resumed.stdout)
    assert summary["scenario"] == "other" and summary["runs"] == 2 and summary["seed"] == 3
    assert without_timings({k: v for k, v in summary.items() if k not in ("command", "written", "wall_s")}) == before
    changed = runner.invoke(app, ["compare", "--out", str(out), "--resume", "--runs", "3", "--workers", "1"])
    assert changed.exit_code == 2
    assert "compare.json: runs: the stored compare has 2, this command 3" in changed.stderr
    assert "--force" in changed.stderr and changed.stderr.strip().count("\n") == 0
    grown = runner.invoke(app, ["compare", "--out", str(out), "--resume", "--force", "--runs", "3", "--workers", "1"])
    assert grown.exit_code == 0, grown.output
    assert json.loads((out / "summary.json").read_text())["algorithms"]["pso"]["runs"] == 3


def test_cli_unknown_algorithm_lists_the_known_ones(tmp_path):
    result = runner.invoke(app, ["compare", "--algorithms", "theta-pso,nope", "--out", str(tmp_path / "x"), *SMALL])
    assert result.exit_code == 2
    assert "unknown algorithm 'nope' (known: theta-pso+cma-polish, " in result.stderr and " pso" in result.stderr
    assert not (tmp_path / "x").exists()


def test_a_record_with_infinite_costs_round_trips_through_json():
    """A cost model that keeps infinities (``cost: spso``): stored as null, read back as inf."""
    from thetaplan.experiments import RunRecord

    record = RunRecord("pso", 0, 1, math.inf, 10.0, math.inf, 0.0, False, None, 1, 4, "max_iterations", 0.1,
                       np.array([math.inf, 5.0]))
    data = json.loads(json.dumps(record.to_dict(), allow_nan=False))
    assert data["cost"] is None and data["history"] == [None, 5.0]
    back = RunRecord.from_dict(data)
    assert back.cost == math.inf and back.violation == math.inf and back.length == 10.0
    np.testing.assert_array_equal(back.history, [math.inf, 5.0])
