"""The fair protocol: seeds kept apart, equal tuning budgets, the outputs, resume, Dask over tcp://, like-for-like."""

import json
import math

import numpy as np
import pytest
from typer.testing import CliRunner

from thetaplan.benchmark import (
    SEARCH_SPACES, Protocol, ecdf_points, held_out_seeds, hitting_evaluations, like_for_like_settings, omnibus,
    run_benchmark, share_interval, tuning_seeds,
)
from thetaplan.cli import app
from thetaplan.errors import InputError
from thetaplan.experiments import Experiment, InProcess
from thetaplan.pipelines import get_pipeline, pipeline_names
from thetaplan.report import without_timings

pytest.importorskip("optuna", reason="the benchmark needs the bench extra")
pytest.importorskip("autorank", reason="the benchmark needs the bench extra")
TINY = Protocol(("pso", "qpso", "theta-pso-paper"), particles=6, iterations=5, runs=5, trials=2, tuning_seeds=1, seed=3)
runner = CliRunner()


def test_every_registered_algorithm_has_a_search_space_of_its_own_parameters():
    for name, space in SEARCH_SPACES.items():
        params = get_pipeline(name).algorithm.params
        assert set(space) <= set(vars(params)), name
        for key, (low, high) in space.items():
            assert low < high and isinstance(getattr(params, key), (int, float))
    assert set(pipeline_names()) <= set(SEARCH_SPACES)
    assert SEARCH_SPACES["graph+ga"] == SEARCH_SPACES["ga"], "a seeded variant is tuned as its optimiser"


def test_protocol_refuses_what_it_cannot_run():
    with pytest.raises(InputError, match="^algorithms: unknown algorithm 'nope'"):
        Protocol(("pso", "nope"))
    with pytest.raises(InputError, match="^runs: must be at least 5"):
        Protocol(("pso",), runs=2)
    with pytest.raises(InputError, match="more than once"):
        Protocol(("pso", "pso"))


def test_tuning_seeds_are_not_held_out_seeds(bridge):
    protocol = Protocol(("pso", "qpso"), runs=30, tuning_seeds=5)
    settings = tuple(protocol.settings(bridge, name) for name in protocol.algorithms)
    held_out = held_out_seeds(Experiment(bridge, settings, 30, protocol.seed))
    assert len(held_out) == 60 and not held_out & set(tuning_seeds(protocol))


def test_settings_carry_the_budget_and_the_published_init(bridge):
    s = Protocol(("spso-paper", "pso")).settings(bridge, "spso-paper", {"cognitive": 2.0})
    assert (s.particles, s.iterations, s.init, s.params.cognitive) == (30, 100, "uniform", 2.0)
    assert Protocol(("pso",)).settings(bridge, "pso").init == "line"


def test_hitting_evaluations_and_ecdf_by_hand():
    history = np.array([10.0, 5.0, 1.02, 1.0])
    assert hitting_evaluations(history, 1.05, particles=7) == 21  # third iteration: 3 × 7
    assert hitting_evaluations(history, 0.5, particles=7) == math.inf
    class Run:  # noqa: D401  (a RunRecord's history is all ecdf_points reads)
        pass
    run = Run()
    run.history = history
    points = ecdf_points([run], best=1.0, particles=7)
    assert len(points) == 9 and set(points) <= {21.0, 28.0} and points[0] == 28.0 and points[-1] == 21.0


def test_like_for_like_uses_equal_hyper_parameters(bridge):
    theta, pso = like_for_like_settings(bridge, 0.5)
    t, p = theta.params, pso.params
    for key in ("cognitive", "social", "inertia", "inertia_decay", "inertia_min", "per_dimension_random"):
        assert getattr(t, key) == getattr(p, key), key
    assert (t.cognitive, t.inertia_decay, t.polish_share) == (1.5, 0.98, 0.0)
    assert t.increment_clamp / math.pi == p.velocity_clamp == 0.5, "the same share of each space's range"
    assert (theta.particles, theta.iterations) == (100, 300), "the paper's budget"


def test_tiny_benchmark_end_to_end_and_resume(bridge, tmp_path):
    result = run_benchmark([bridge], TINY, tmp_path, InProcess)
    names = {p.name for p in result.written}
    assert names == {"curves.png", "ecdf.png", "cd.png", "benchmark.md", "benchmark.json"}
    for name in TINY.algorithms:
        t = result.tuning["bridge"][name]
        assert len(t["trials"]) == 2 and t["value"] <= t["default_value"], "the defaults are the first trial"
    assert {r.algorithm for r in result.comparisons["bridge"].records} == set(TINY.algorithms)
    stats = result.stats["all scenarios"]
    assert stats["omnibus"]["test"] == "friedman" and 0 <= stats["omnibus"]["p"] <= 1
    assert [t["b"] for t in stats["holm"]] == ["qpso", "theta-pso-paper"]
    assert all(t["p_holm"] >= t["p"] for t in stats["holm"]), "Holm only raises p-values"
    first = json.loads((tmp_path / "benchmark.json").read_text())
    run_benchmark([bridge], TINY, tmp_path, InProcess, resume=True)
    assert without_timings(json.loads((tmp_path / "benchmark.json").read_text())) == without_timings(first)
    with pytest.raises(InputError, match="already holds a benchmark"):
        run_benchmark([bridge], TINY, tmp_path, InProcess)


def test_cli_on_a_dask_tcp_scheduler_gives_the_in_process_result(bridge, tmp_path):
    distributed = pytest.importorskip("distributed", reason="Dask is an optional extra")
    args = ["benchmark", "--algorithms", "pso,qpso", "--particles", "6", "--iterations", "5", "--runs", "5",
            "--trials", "2", "--tuning-seeds", "1", "--seed", "3", "--no-like-for-like"]
    local = runner.invoke(app, [*args, "--workers", "1", "--out", str(tmp_path / "a")])
    assert local.exit_code == 0, local.output
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=":0") as cluster:
        assert cluster.scheduler_address.startswith("tcp://")
        remote = runner.invoke(app, [*args, "--dask", cluster.scheduler_address, "--out", str(tmp_path / "b")])
    assert remote.exit_code == 0, remote.output
    a, b = (json.loads((tmp_path / d / "benchmark.json").read_text()) for d in "ab")
    assert without_timings(a) == without_timings(b)


def test_cli_bad_setting_is_one_line():
    result = runner.invoke(app, ["benchmark", "--set", "colour=red", "--out", "/tmp/never-written"])
    assert result.exit_code == 2 and result.stderr.count("\n") == 1 and "--set: expected KEY=VALUE" in result.stderr


def test_two_algorithms_get_the_unpaired_test_with_its_reason():
    """Hand-worked: 3 runs each, every run of a below every run of b: U = 0, exact two-sided p = 2 / C(6, 3) = 0.1;
    pooled ranks 1-3 and 4-6. autorank's paired Wilcoxon would have paired run i of a with run i of b."""
    import pandas as pd

    result = omnibus(pd.DataFrame({"a": [1.0, 3.0, 2.0], "b": [6.0, 4.0, 5.0]}))
    assert result["test"] == "mann-whitney-u" and "unpaired" in result["why"] and result["cd"] is None
    assert result["p"] == pytest.approx(0.1)
    assert result["mean_ranks"] == {"a": 2.0, "b": 5.0}
    middle = omnibus(pd.DataFrame({"a": [1.0, 4.0], "b": [2.0, 3.0]}))
    assert middle["p"] == pytest.approx(1.0), "ranks of a: 1, 4, U = 2 = n1 n2 / 2: the most central value"


def test_mode_share_interval_is_clopper_pearson():
    """0 of 10: the exact upper limit solves (1 - p)^10 = 0.025, p = 1 - 0.025^(1/10) = 0.30850; k and n - k give
    mirrored intervals; the issue's 18/30 good-mode share: its interval holds 0.6 and is wide (about 0.41-0.77)."""
    assert share_interval(0, 10) == (0.0, pytest.approx(1 - 0.025 ** 0.1))
    low, high = share_interval(18, 30)
    mirrored = share_interval(12, 30)
    assert (low, high) == (pytest.approx(1 - mirrored[1]), pytest.approx(1 - mirrored[0]))
    assert 0.40 < low < 0.42 and 0.76 < high < 0.78
    assert share_interval(0, 0) == (0.0, 1.0)
