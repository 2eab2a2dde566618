"""thetaplan.experiments: seeds, statistics, backends, resume and the ``compare`` command."""

import json
import sys

import numpy as np
import pytest
from scipy.stats import mannwhitneyu
from typer.testing import CliRunner

from thetaplan import plan
from thetaplan.cli import app
from thetaplan.errors import InputError
from thetaplan.experiments import (
    CompareInterrupted, Dask, Experiment, InProcess, ProcessPool, RunRecord, algorithm_stats, iterations_to_reach,
    mann_whitney, run_compare, summarize, without_timings,
)

BUDGET = dict(particles=20, iterations=30)  # small and fast; pinned so no default can change what is compared
RUNS = 4
runner = CliRunner()


@pytest.fixture(scope="module")
def experiment(bridge):
    return Experiment.resolve(bridge, ["theta-pso", "pso"], RUNS, seed=7, **BUDGET)


@pytest.fixture(scope="module")
def baseline(experiment, tmp_path_factory):
    """An uninterrupted compare in this process: the reference every other way of running must reproduce."""
    return run_compare(experiment, tmp_path_factory.mktemp("baseline"), InProcess())


def record(algorithm, index, history, feasible=True, length=100.0):
    history = np.array(history, dtype=float)
    return RunRecord(algorithm, index, seed=index, cost=float(history[-1]), length=length, violation=0.0,
                     altitude=0.0, feasible=feasible, clearance=1.0,
                     iterations_to_converge=int(np.argmax(history <= history[-1] * 1.001)) + 1,
                     evaluations=10, status="max_iterations", elapsed_s=0.5, history=history)


# --- seeds ---


def test_run_seeds_are_spawned_from_one_seed_sequence(experiment, bridge):
    specs = experiment.specs()
    assert [s.key for s in specs] == [(a, i) for a in ("theta-pso", "pso") for i in range(RUNS)]
    for j, name in enumerate(experiment.algorithms):
        for s in (s for s in specs if s.algorithm == name):
            documented = np.random.SeedSequence(7, spawn_key=(j, s.index)).generate_state(1, dtype=np.uint32)[0]
            assert s.settings.seed == int(documented)
    assert len({s.settings.seed for s in specs}) == len(specs)
    assert [s.settings.seed for s in experiment.specs()] == [s.settings.seed for s in specs]
    more = Experiment.resolve(bridge, ["theta-pso", "pso"], RUNS + 3, seed=7, **BUDGET).specs()
    assert {s.key: s.settings.seed for s in more if s.index < RUNS} == {s.key: s.settings.seed for s in specs}


def test_a_run_is_replayed_by_plan_with_its_recorded_seed(baseline, bridge):
    r = baseline.records[RUNS + 1]  # the second pso run
    replay = plan(bridge, algorithm=r.algorithm, seed=r.seed, **BUDGET)
    assert replay.cost["total"] == r.cost
    np.testing.assert_array_equal(replay.history, r.history)


# --- statistics (hand-worked) ---


def test_algorithm_statistics_against_hand_worked_values():
    runs = [
        record("a", 0, [200, 150, 100], length=90),  # converges at 3; reaches 101 at 3
        record("a", 1, [120, 110, 110], feasible=False, length=95),  # converges at 2; never reaches 101
        record("a", 2, [300, 130, 130], length=99),  # converges at 2; never reaches 101
    ]
    s = algorithm_stats(runs, best_any=100.0)
    assert s["runs"] == 3 and s["feasible"] == 2 and s["feasible_rate"] == pytest.approx(2 / 3)
    c = s["cost"]
    assert (c["min"], c["median"], c["max"]) == (100, 110, 130)
    assert c["mean"] == pytest.approx(340 / 3)
    assert c["std"] == pytest.approx(np.sqrt(((100 - 340 / 3) ** 2 + (110 - 340 / 3) ** 2 + (130 - 340 / 3) ** 2) / 2))
    assert (c["q1"], c["q3"]) == (105, 120)  # linear interpolation between sorted 100, 110, 130
    assert s["median_length"] == 95
    assert s["iterations_to_converge"] == {"median": 2, "q1": 2, "q3": 2.5, "iqr": 0.5}
    assert s["iterations_to_best"] == {"reached": 1, "not_reached": 2, "median": 3, "q1": 3, "q3": 3, "iqr": 0}
    assert s["median_elapsed_s"] == 0.5


def test_nobody_reaching_the_yardstick_is_reported_as_such():
    s = algorithm_stats([record("a", 0, [300, 200])], best_any=100.0)
    assert s["iterations_to_best"] == {"reached": 0, "not_reached": 1, "median": None, "q1": None, "q3": None,
                                       "iqr": None}
    assert iterations_to_reach(np.array([5.0, 3.0, 1.0]), 3.0) == 2
    assert iterations_to_reach(np.array([5.0]), 3.0) is None


def test_summary_uses_the_best_run_of_any_algorithm_as_yardstick(experiment):
    runs = [record("theta-pso", 0, [200, 100]), record("theta-pso", 1, [130, 120]),
            record("pso", 0, [105, 101]), record("pso", 1, [400, 400])]
    s = summarize(experiment, runs)
    assert s["best_cost_any_run"] == 100 and s["yardstick_cost"] == pytest.approx(101)
    assert s["algorithms"]["theta-pso"]["iterations_to_best"]["median"] == 2
    assert s["algorithms"]["pso"]["iterations_to_best"] == {"reached": 1, "not_reached": 1, "median": 2, "q1": 2,
                                                           "q3": 2, "iqr": 0}
    (test,) = s["tests"]
    assert (test["a"], test["b"]) == ("theta-pso", "pso")
    assert test["cost"]["p"] == mannwhitneyu([100, 120], [101, 400], alternative="two-sided").pvalue


def test_mann_whitney_matches_scipy_and_the_exact_value():
    separated = mann_whitney([1, 2, 3, 4], [5, 6, 7, 8])
    assert separated == {"U": 0.0, "p": pytest.approx(2 / 70)}  # exact: 2 of C(8, 4) orderings are this extreme
    rng = np.random.default_rng(3)
    a, b = rng.normal(0, 1, 30), rng.normal(0.5, 1, 30)
    expected = mannwhitneyu(a, b, alternative="two-sided")
    assert mann_whitney(a, b) == {"U": expected.statistic, "p": expected.pvalue}
    ties = mann_whitney([68, 70, 70, 102], [70, 102, 102, 110])
    assert ties["p"] == mannwhitneyu([68, 70, 70, 102], [70, 102, 102, 110], alternative="two-sided").pvalue


# --- backends: the same seeds give the same summary ---


def test_process_pool_gives_the_same_summary_as_one_process(experiment, baseline, tmp_path):
    pooled = run_compare(experiment, tmp_path, ProcessPool(2))
    assert without_timings(pooled.summary) == without_timings(baseline.summary)
    assert json.loads((tmp_path / "summary.json").read_text())["algorithms"].keys() == {"theta-pso", "pso"}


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
    other = Experiment.resolve(bridge, ["theta-pso", "pso"], RUNS, seed=7, particles=20, iterations=31)
    with pytest.raises(InputError, match=r"compare.json: settings.theta-pso.iterations: the stored compare has 30, this command 31"):
        run_compare(other, tmp_path, InProcess(), resume=True)


def test_resume_may_add_runs(experiment, bridge, baseline, tmp_path):
    run_compare(experiment, tmp_path, InProcess())
    more = Experiment.resolve(bridge, ["theta-pso", "pso"], RUNS + 1, seed=7, **BUDGET)
    grown = run_compare(more, tmp_path, InProcess(), resume=True)
    kept = [(r.key, r.seed, r.cost) for r in grown.records if r.index < RUNS]
    assert kept == [(r.key, r.seed, r.cost) for r in baseline.records]
    assert grown.summary["algorithms"]["pso"]["runs"] == RUNS + 1


def test_bad_experiments_are_input_errors(bridge):
    with pytest.raises(InputError, match=r"--algorithms: unknown algorithm 'cma' \(known: theta-pso, "):
        Experiment.resolve(bridge, ["theta-pso", "cma"], 2)
    with pytest.raises(InputError, match="more than once"):
        Experiment.resolve(bridge, ["pso", "pso"], 2)
    with pytest.raises(InputError, match="--dask"):
        Dask("localhost", None)


def test_dask_without_distributed_is_an_input_error_and_writes_nothing(experiment, monkeypatch, tmp_path):
    monkeypatch.setitem(sys.modules, "distributed", None)  # import distributed now raises ImportError
    with pytest.raises(InputError, match=r"--dask: Dask is not installed: pip install 'thetaplan\[dask\]'"):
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
        assert h["pso"].shape == (2, 15) and h["theta-pso.seed"].shape == (2,)
    before = (out / "summary.json").read_bytes()
    again = runner.invoke(app, ["compare", "--out", str(out), *SMALL])
    assert again.exit_code == 2
    assert again.stderr.strip().count("\n") == 0 and "--force" in again.stderr
    assert (out / "summary.json").read_bytes() == before
    resumed = runner.invoke(app, ["compare", "--out", str(out), "--resume", *SMALL])
    assert resumed.exit_code == 0, resumed.output
    assert without_timings(json.loads((out / "summary.json").read_text())) == without_timings(json.loads(before))


def test_cli_unknown_algorithm_lists_the_known_ones(tmp_path):
    result = runner.invoke(app, ["compare", "--algorithms", "theta-pso,nope", "--out", str(tmp_path / "x"), *SMALL])
    assert result.exit_code == 2
    assert "unknown algorithm 'nope' (known: theta-pso, " in result.stderr and " pso" in result.stderr
    assert not (tmp_path / "x").exists()
