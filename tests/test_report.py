"""thetaplan.report: the statistics of a compare against hand-worked values and scipy."""

import numpy as np
import pytest
from scipy.stats import mannwhitneyu

from thetaplan.experiments import Experiment, RunRecord
from thetaplan.report import algorithm_stats, iterations_to_reach, mann_whitney, summarize


@pytest.fixture(scope="module")
def experiment(bridge):
    return Experiment.resolve(bridge, ["theta-pso+cma-polish", "pso"], 2, seed=7, particles=20, iterations=30)


def record(algorithm, index, history, feasible=True, length=100.0):
    history = np.array(history, dtype=float)
    return RunRecord(algorithm, index, seed=index, cost=float(history[-1]), length=length, violation=0.0,
                     altitude=0.0, feasible=feasible, clearance=1.0,
                     iterations_to_converge=int(np.argmax(history <= history[-1] * 1.001)) + 1,
                     evaluations=10, status="max_iterations", elapsed_s=0.5, history=history)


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
    runs = [record("theta-pso+cma-polish", 0, [200, 100]), record("theta-pso+cma-polish", 1, [130, 120]),
            record("pso", 0, [105, 101]), record("pso", 1, [400, 400])]
    s = summarize(experiment, runs)
    assert s["best_cost_any_run"] == 100 and s["yardstick_cost"] == pytest.approx(101)
    assert s["algorithms"]["theta-pso+cma-polish"]["iterations_to_best"]["median"] == 2
    assert s["algorithms"]["pso"]["iterations_to_best"] == {"reached": 1, "not_reached": 1, "median": 2, "q1": 2,
                                                           "q3": 2, "iqr": 0}
    (test,) = s["tests"]
    assert (test["a"], test["b"]) == ("theta-pso+cma-polish", "pso")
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
