"""Many seeded plans of several algorithms on one scenario with one budget: run them, keep them, compare them.

Seeds. Run ``i`` (0-based) of the ``j``-th algorithm given (0-based, in the order of ``--algorithms``) plans with the
integer seed ``SeedSequence(seed).spawn(A)[j].spawn(R)[i].generate_state(1)[0]`` (a uint32; A algorithms, R runs),
which is the same as ``SeedSequence(seed, spawn_key=(j, i)).generate_state(1)[0]``. It is recorded in ``runs.csv``;
``thetaplan plan --algorithm NAME --seed SEED`` with the same budget options replays that run exactly.

Runs go to a :class:`Backend` (in this process, a local process pool or a Dask cluster); every result depends only on
its seed, so all backends give the same records. Each finished run is written at once to ``DIR/runs/`` (see
:class:`CompareStore`), so an interruption loses only the runs in flight and ``--resume`` continues.
"""

from __future__ import annotations

import contextlib
import csv
import dataclasses
import functools
import io
import itertools
import json
import logging
import math
import multiprocessing
import os
import signal
from abc import ABC, abstractmethod
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Iterable, Iterator, Sequence

import numpy as np
from scipy.stats import mannwhitneyu

from thetaplan.atomic import write_atomic, write_text_atomic
from thetaplan.errors import InputError
from thetaplan.optimizers import get_algorithm, iterations_to_converge
from thetaplan.planner import PlannerSettings, plan
from thetaplan.scenario import Scenario

COMPARE_FORMAT = "thetaplan-compare/1"
RUN_FORMAT = "thetaplan-compare-run/1"
YARDSTICK_TOL = 1e-2  # iterations_to_best: within 1 % of the best final cost of any run of any algorithm
DEFINITIONS = {
    "seed": "run i of the j-th algorithm uses SeedSequence(seed, spawn_key=(j, i)).generate_state(1)[0] "
    "(= SeedSequence(seed).spawn(A)[j].spawn(R)[i]); replay with `thetaplan plan --algorithm NAME --seed SEED`; settings.NAME.seed is the root seed",
    "cost": "final best cost J of a run (eq. 10, total of length, weighted violation and altitude terms)",
    "feasible_rate": "share of runs whose plan is collision-free and inside the bounds by the exact certificate",
    "iterations_to_converge": "first iteration (1-based) whose best cost is within 0.1 % of the run's final best",
    "iterations_to_best": "first iteration (1-based) whose best cost is within 1 % of best_cost_any_run, the best "
    "final cost of any run of any algorithm; runs that never get there are counted in not_reached",
    "mann_whitney": "two-sided Mann-Whitney U test (scipy.stats.mannwhitneyu, method 'auto') between the two "
    "algorithms' samples; p is null when it is undefined",
    "quartiles": "numpy.percentile, linear interpolation; iqr = q3 - q1",
    "timings": "every timing is under a key ending in _s and differs between machines; nothing else does",
}


# --- the experiment -------------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class RunSpec:
    """One run to do: the ``index``-th run of ``algorithm`` with fully resolved ``settings`` (seed included)."""

    algorithm: str
    index: int
    settings: PlannerSettings

    @property
    def key(self) -> tuple[str, int]:
        return self.algorithm, self.index


@dataclass(frozen=True)
class Experiment:
    """``runs`` seeded plans of each algorithm on ``scenario``; ``settings`` one per algorithm (seed = ``seed``)."""

    scenario: Scenario
    settings: tuple[PlannerSettings, ...]
    runs: int
    seed: int

    @classmethod
    def resolve(
        cls, scenario: Scenario, algorithms: Sequence[str], runs: int, seed: int = 0, **overrides: Any
    ) -> "Experiment":
        """Settings per algorithm: defaults, the scenario's ``planner`` section, then ``overrides`` not None."""
        if not algorithms:
            raise InputError(None, "--algorithms", "name at least one algorithm")
        duplicates = sorted({a for a in algorithms if list(algorithms).count(a) > 1})
        if duplicates:
            raise InputError(None, "--algorithms", f"{', '.join(duplicates)} given more than once")
        if runs < 1:
            raise InputError(None, "--runs", f"must be at least 1 (got {runs})")
        for name in algorithms:
            try:
                get_algorithm(name)
            except InputError as exc:
                raise InputError(None, "--algorithms", exc.problem) from None
        settings = tuple(
            PlannerSettings.resolve(scenario, **{**overrides, "algorithm": name, "seed": seed, "restarts": 1}) for name in algorithms
        )
        return cls(scenario, settings, runs, seed)

    @property
    def algorithms(self) -> list[str]:
        return [s.algorithm for s in self.settings]

    def specs(self) -> list[RunSpec]:
        """Every run, algorithm by algorithm, each with its own seed (see the module docstring)."""
        root = np.random.SeedSequence(self.seed)
        return [
            RunSpec(s.algorithm, i, dataclasses.replace(s, seed=run_seed(child)))
            for s, per_algorithm in zip(self.settings, root.spawn(len(self.settings)))
            for i, child in enumerate(per_algorithm.spawn(self.runs))
        ]

    def manifest(self) -> dict[str, Any]:
        """What a resumed compare must share with the stored one (the number of runs may grow or shrink)."""
        return _json_roundtrip({
            "format": COMPARE_FORMAT,
            "seed": self.seed,
            "algorithms": self.algorithms,
            "settings": {s.algorithm: dataclasses.replace(s, seed=self.seed).to_dict() for s in self.settings},
            "scenario": self.scenario.model_dump(mode="json"),
        })


def run_seed(sequence: np.random.SeedSequence) -> int:
    """The integer seed a run gives to ``plan`` (and a user to ``thetaplan plan --seed``)."""
    return int(sequence.generate_state(1, dtype=np.uint32)[0])


# --- one run --------------------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class RunRecord:
    """What a finished run leaves: its outcome and its best cost per iteration."""

    algorithm: str
    index: int
    seed: int
    cost: float  # final best J
    length: float  # J1 of the final path, m
    violation: float  # J2
    altitude: float  # J3
    feasible: bool  # by the exact certificate
    clearance: float | None  # m to the nearest obstacle surface (None: no obstacle in reach)
    iterations_to_converge: int
    evaluations: int
    status: str
    elapsed_s: float
    history: np.ndarray  # best cost per iteration, (iterations,)

    @property
    def key(self) -> tuple[str, int]:
        return self.algorithm, self.index

    def to_dict(self) -> dict[str, Any]:
        d = dataclasses.asdict(self)
        d["history"] = self.history.tolist()
        return d

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> "RunRecord":
        fields = {f.name for f in dataclasses.fields(cls)}
        return cls(**{**{k: v for k, v in d.items() if k in fields}, "history": np.array(d["history"], dtype=float)})


def run_one(scenario: Scenario, spec: RunSpec) -> RunRecord:
    """Plan ``spec`` on ``scenario`` (top level, so worker processes and Dask can call it)."""
    result = plan(scenario, spec.settings)
    clearance = result.certificate.clearance
    return RunRecord(
        algorithm=spec.algorithm, index=spec.index, seed=spec.settings.seed,
        cost=result.cost["total"], length=result.cost["length"], violation=result.cost["violation"],
        altitude=result.cost["altitude"], feasible=result.feasible,
        clearance=clearance if math.isfinite(clearance) else None,
        iterations_to_converge=result.iterations_to_converge, evaluations=result.evaluations,
        status=result.status, elapsed_s=result.elapsed_s, history=result.history,
    )


# --- where runs are executed ----------------------------------------------------------------------------------------


class Backend(ABC):
    """Runs ``fn`` over items and yields the results as they finish (a context manager owning its workers)."""

    def __enter__(self) -> "Backend":
        return self

    def __exit__(self, *exc: Any) -> None:
        return None

    @abstractmethod
    def map_unordered(self, fn: Callable[[Any], Any], items: Sequence[Any]) -> Iterator[Any]:
        """``fn(item)`` for every item, in the order they finish."""


class InProcess(Backend):
    """One run after the other in this process (``--workers 1``)."""

    def map_unordered(self, fn, items):
        return map(fn, items)


class ProcessPool(Backend):
    """A local :class:`concurrent.futures.ProcessPoolExecutor` (forkserver: safe beside the progress bar's thread)."""

    def __init__(self, workers: int):
        self.workers = workers

    def __enter__(self):
        context = multiprocessing.get_context("forkserver")
        context.set_forkserver_preload([__name__])
        self.executor = ProcessPoolExecutor(self.workers, mp_context=context)
        return self

    def __exit__(self, *exc):
        self.executor.shutdown(wait=exc[0] is None, cancel_futures=True)

    def map_unordered(self, fn, items):
        pending = {self.executor.submit(fn, item) for item in items}
        while pending:
            done, pending = wait(pending, return_when=FIRST_COMPLETED)
            yield from (future.result() for future in done)


class Dask(Backend):
    """A Dask cluster: ``local`` starts a :class:`distributed.LocalCluster`, else ``address`` (``tcp://HOST:PORT``)."""

    def __init__(self, address: str, workers: int | None):
        if address != "local" and "://" not in address:
            raise InputError(None, "--dask", f"expected 'local' or a scheduler address like tcp://HOST:8786 (got {address!r})")
        self.address, self.workers = address, workers

    def __enter__(self):
        try:
            import distributed
        except ImportError:
            raise InputError(None, "--dask", "Dask is not installed: pip install 'thetaplan[dask]'") from None
        self._as_completed = distributed.as_completed
        self.cluster = None
        try:
            if self.address == "local":
                with _sigint_ignored():  # the workers inherit it: Ctrl-C stops this process, which closes them
                    self.cluster = distributed.LocalCluster(
                        n_workers=self.workers or os.cpu_count(), threads_per_worker=1, processes=True,
                        dashboard_address=None, silence_logs=logging.ERROR,
                    )
            target = self.cluster if self.cluster is not None else self.address
            self.client = distributed.Client(target, timeout="10s")
        except OSError as exc:
            raise InputError(None, "--dask", f"cannot reach the Dask scheduler {self.address} ({exc})") from None
        return self

    def __exit__(self, *exc):
        self.client.close()
        if self.cluster is not None:
            self.cluster.close()

    def map_unordered(self, fn, items):
        futures = self.client.map(fn, list(items), pure=False)
        try:
            yield from (future.result() for future in self._as_completed(futures))
        finally:
            self.client.cancel(futures)


@contextlib.contextmanager
def _sigint_ignored() -> Iterator[None]:
    """Ignore SIGINT while child processes are started (they inherit it), then restore the handler."""
    previous = signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, previous)


def make_backend(workers: int | None = None, dask: str | None = None) -> Backend:
    """The backend for ``--workers``/``--dask``: Dask if given, else a process pool (default: all cores)."""
    if dask is not None:
        return Dask(dask, workers)
    workers = workers or os.cpu_count() or 1
    return InProcess() if workers == 1 else ProcessPool(workers)


# --- the output folder ----------------------------------------------------------------------------------------------


class CompareStore:
    """The folder of a compare: ``compare.json`` (the settings), ``runs/`` (one JSON per finished run), the outputs."""

    OUTPUTS = ("summary.json", "runs.csv", "table2.md", "convergence.png", "histories.npz")

    def __init__(self, folder: str | Path):
        self.folder = Path(folder)
        self.manifest_path = self.folder / "compare.json"
        self.runs_dir = self.folder / "runs"

    def run_path(self, key: tuple[str, int]) -> Path:
        return self.runs_dir / f"{key[0]}-{key[1]:04d}.json"

    def _run_files(self) -> list[Path]:
        return sorted(self.runs_dir.glob("*.json")) if self.runs_dir.is_dir() else []

    def holds_compare(self) -> bool:
        return self.manifest_path.exists() or bool(self._run_files()) or (self.folder / "summary.json").exists()

    def check(self, experiment: Experiment, resume: bool = False, force: bool = False) -> dict[tuple[str, int], RunRecord] | None:
        """Validate the folder for ``experiment`` (nothing written): the finished runs to keep, or None to start afresh."""
        if self.folder.exists() and not self.folder.is_dir():
            raise InputError(self.folder, None, "--out must be a folder, this is a file")
        if resume and force:
            raise InputError(None, "--force", "cannot be combined with --resume (resume keeps runs, force drops them)")
        if resume and self.manifest_path.exists():
            self._check_manifest(experiment.manifest())
            return self._finished_runs(experiment)
        if self.holds_compare() and not force:
            hint = "it has no compare.json to resume from" if resume else "use --resume to continue it"
            raise InputError(self.folder, None, f"already holds a compare; {hint}, or --force to start over")
        return None

    def begin(self, experiment: Experiment, afresh: bool) -> None:
        """Write the manifest; ``afresh``: first delete the runs and outputs of an earlier compare."""
        if afresh:
            for path in [*self._run_files(), *(self.folder / name for name in self.OUTPUTS)]:
                path.unlink(missing_ok=True)
        write_text_atomic(self.manifest_path, json.dumps(experiment.manifest(), indent=1) + "\n")

    def _check_manifest(self, manifest: dict[str, Any]) -> None:
        difference = _first_difference(_read_json(self.manifest_path), manifest)
        if difference is not None:
            where, stored, now = difference
            raise InputError(
                self.manifest_path, where, f"the stored compare has {stored!r}, this command {now!r}; "
                "repeat its options, or use --force to start over",
            )

    def _finished_runs(self, experiment: Experiment) -> dict[tuple[str, int], RunRecord]:
        done = {}
        for spec in experiment.specs():
            path = self.run_path(spec.key)
            if path.exists():
                data = _read_json(path)
                if data.get("format") != RUN_FORMAT or data.get("settings") != _json_roundtrip(spec.settings.to_dict()):
                    raise InputError(path, "settings", "this run was made with other settings; use --force to start over")
                try:
                    done[spec.key] = RunRecord.from_dict(data["record"])
                except (KeyError, TypeError, ValueError) as exc:
                    raise InputError(path, "record", f"not a finished run ({exc}); delete the file to redo it") from None
        return done

    def save_run(self, spec: RunSpec, record: RunRecord) -> Path:
        data = {"format": RUN_FORMAT, "settings": spec.settings.to_dict(), "record": record.to_dict()}
        return write_text_atomic(self.run_path(spec.key), json.dumps(data, allow_nan=False) + "\n")

    def write_outputs(self, summary: dict[str, Any], records: Sequence[RunRecord]) -> list[Path]:
        """Write summary.json, runs.csv, table2.md, convergence.png and histories.npz (each atomically)."""
        f = self.folder
        return [
            write_text_atomic(f / "summary.json", json.dumps(summary, indent=1, allow_nan=False) + "\n"),
            write_text_atomic(f / "runs.csv", runs_csv(records, summary["best_cost_any_run"])),
            write_text_atomic(f / "table2.md", table2_markdown(summary)),
            write_atomic(f / "convergence.png", lambda tmp: convergence_figure(summary, records, tmp)),
            write_atomic(f / "histories.npz", lambda tmp: _write_histories(records, tmp)),
        ]


def _read_json(path: Path) -> dict[str, Any]:
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise InputError(path, None, f"cannot read it ({exc})") from None
    if not isinstance(data, dict):
        raise InputError(path, None, "expected a JSON object")
    return data


def _first_difference(stored: Any, now: Any, where: str = "") -> tuple[str, Any, Any] | None:
    """The first dotted key path where two JSON values differ, with both values; None if they are equal."""
    if isinstance(stored, dict) and isinstance(now, dict):
        for key in [*now, *(k for k in stored if k not in now)]:
            found = _first_difference(stored.get(key), now.get(key), f"{where}.{key}" if where else str(key))
            if found is not None:
                return found
        return None
    return None if stored == now else (where, stored, now)


def _json_roundtrip(data: Any) -> Any:
    return json.loads(json.dumps(data))


# --- running a compare ----------------------------------------------------------------------------------------------


class CompareInterrupted(KeyboardInterrupt):
    """Ctrl-C during a compare: ``kept`` of ``total`` runs are stored and ``--resume`` continues."""

    def __init__(self, kept: int, total: int, folder: Path):
        self.kept, self.total, self.folder = kept, total, folder
        super().__init__(f"interrupted: {kept} of {total} runs kept in {folder}; continue with --resume")


@dataclass(frozen=True)
class Comparison:
    summary: dict[str, Any]
    records: list[RunRecord]
    written: list[Path]


def run_compare(
    experiment: Experiment,
    out: str | Path,
    backend: Backend | None = None,
    *,
    resume: bool = False,
    force: bool = False,
    progress: Callable[[int, int, RunRecord | None], None] | None = None,
) -> Comparison:
    """Do every run of ``experiment`` not yet in ``out`` (storing each as it ends), then write the outputs.

    ``progress(finished, total, record)`` is called once before the first new run (record None) and after each.
    """
    store = CompareStore(out)
    kept = store.check(experiment, resume=resume, force=force)
    done = dict(kept or {})
    specs = experiment.specs()
    todo = [s for s in specs if s.key not in done]
    by_key = {s.key: s for s in specs}
    try:
        with backend or make_backend() as workers:  # a backend that cannot start leaves the folder untouched
            store.begin(experiment, afresh=kept is None)
            if progress:
                progress(len(done), len(specs), None)
            for record in workers.map_unordered(functools.partial(run_one, experiment.scenario), todo):
                store.save_run(by_key[record.key], record)
                done[record.key] = record
                if progress:
                    progress(len(done), len(specs), record)
    except KeyboardInterrupt:
        raise CompareInterrupted(len(done), len(specs), store.runs_dir) from None
    records = [done[s.key] for s in specs]
    summary = summarize(experiment, records)
    return Comparison(summary, records, store.write_outputs(summary, records))


# --- statistics -----------------------------------------------------------------------------------------------------


def quartiles(values: Iterable[float]) -> dict[str, float | None]:
    """``median``, ``q1``, ``q3`` and ``iqr`` of ``values`` (all None when there are none)."""
    v = np.asarray(list(values), dtype=float)
    if v.size == 0:
        return {"median": None, "q1": None, "q3": None, "iqr": None}
    q1, median, q3 = (float(q) for q in np.percentile(v, [25, 50, 75]))
    return {"median": median, "q1": q1, "q3": q3, "iqr": q3 - q1}


def iterations_to_reach(history: np.ndarray, threshold: float) -> int | None:
    """First iteration (1-based) whose best cost is ≤ ``threshold``; None if the run never gets there."""
    reached = np.flatnonzero(np.asarray(history) <= threshold)
    return int(reached[0]) + 1 if reached.size else None


def yardstick(best_any: float) -> float:
    """The cost every algorithm is timed to: within 1 % of the best final cost of any run."""
    return best_any + YARDSTICK_TOL * abs(best_any)


def algorithm_stats(records: Sequence[RunRecord], best_any: float) -> dict[str, Any]:
    """The summary of one algorithm's runs (keys as in docs/compare.md)."""
    cost = np.array([r.cost for r in records])
    reach = [iterations_to_reach(r.history, yardstick(best_any)) for r in records]
    reached = [k for k in reach if k is not None]
    return {
        "runs": len(records),
        "feasible": sum(r.feasible for r in records),
        "feasible_rate": sum(r.feasible for r in records) / len(records),
        "cost": {
            "min": float(cost.min()), "median": float(np.median(cost)), "mean": float(cost.mean()),
            "max": float(cost.max()), "std": float(cost.std(ddof=1)) if len(cost) > 1 else 0.0,
            "q1": float(np.percentile(cost, 25)), "q3": float(np.percentile(cost, 75)),
        },
        "median_length": float(np.median([r.length for r in records])),
        "iterations_to_converge": quartiles(r.iterations_to_converge for r in records),
        "iterations_to_best": {"reached": len(reached), "not_reached": len(records) - len(reached), **quartiles(reached)},
        "median_elapsed_s": float(np.median([r.elapsed_s for r in records])),
    }


def mann_whitney(a: Sequence[float], b: Sequence[float]) -> dict[str, float | None]:
    """Two-sided Mann–Whitney U of ``a`` against ``b``: ``U`` (of ``a``) and ``p`` (None if undefined)."""
    result = mannwhitneyu(np.asarray(a, dtype=float), np.asarray(b, dtype=float), alternative="two-sided")
    u, p = float(result.statistic), float(result.pvalue)
    return {"U": u, "p": p if math.isfinite(p) else None}


def pairwise_tests(by_algorithm: dict[str, Sequence[RunRecord]]) -> list[dict[str, Any]]:
    """Mann–Whitney U on final costs and on iterations-to-converge for every pair of algorithms."""
    return [
        {
            "a": a, "b": b,
            "cost": mann_whitney([r.cost for r in by_algorithm[a]], [r.cost for r in by_algorithm[b]]),
            "iterations_to_converge": mann_whitney(
                [r.iterations_to_converge for r in by_algorithm[a]], [r.iterations_to_converge for r in by_algorithm[b]]
            ),
        }
        for a, b in itertools.combinations(by_algorithm, 2)
    ]


def summarize(experiment: Experiment, records: Sequence[RunRecord]) -> dict[str, Any]:
    """``summary.json``: settings, definitions, per-algorithm statistics and the pairwise tests."""
    by_algorithm = {name: sorted((r for r in records if r.algorithm == name), key=lambda r: r.index)
                    for name in experiment.algorithms}
    best_any = min(r.cost for r in records)
    manifest = experiment.manifest()
    return {
        "format": COMPARE_FORMAT,
        "scenario": experiment.scenario.name,
        "seed": experiment.seed,
        "runs": experiment.runs,
        "settings": manifest["settings"],
        "definitions": DEFINITIONS,
        "best_cost_any_run": best_any,
        "yardstick_cost": yardstick(best_any),
        "algorithms": {name: algorithm_stats(rs, best_any) for name, rs in by_algorithm.items()},
        "tests": pairwise_tests(by_algorithm),
    }


def without_timings(data: Any) -> Any:
    """``data`` with every key ending in ``_s`` removed, recursively (what must be equal for equal seeds)."""
    if isinstance(data, dict):
        return {k: without_timings(v) for k, v in data.items() if not k.endswith("_s")}
    if isinstance(data, list):
        return [without_timings(v) for v in data]
    return data


# --- the other outputs ----------------------------------------------------------------------------------------------

CSV_COLUMNS = (
    "algorithm", "run", "seed", "cost", "length", "violation", "altitude", "feasible", "clearance",
    "iterations_to_converge", "iterations_to_best", "iterations", "evaluations", "status", "elapsed_s",
)


def runs_csv(records: Sequence[RunRecord], best_any: float) -> str:
    """``runs.csv``: one row per run (columns :data:`CSV_COLUMNS`; empty iterations_to_best: never reached)."""
    rows = [
        {
            **{k: getattr(r, k) for k in CSV_COLUMNS if hasattr(r, k)},
            "run": r.index, "iterations": len(r.history),
            "iterations_to_best": iterations_to_reach(r.history, yardstick(best_any)),
        }
        for r in records
    ]
    return _csv_text(rows)


def _csv_text(rows: list[dict[str, Any]]) -> str:
    buffer = io.StringIO()
    writer = csv.DictWriter(buffer, fieldnames=CSV_COLUMNS, lineterminator="\n")
    writer.writeheader()
    writer.writerows(rows)
    return buffer.getvalue()


PAPER_TABLE2 = {"pso": (112.43, 143.0, 102), "theta-pso": (111.02, 142.84, 68)}  # min cost, max cost, iterations


def _fmt(value: float | None, spec: str = ".2f") -> str:
    return "—" if value is None else format(value, spec)


def table2_markdown(summary: dict[str, Any]) -> str:
    """``table2.md``: the paper's Table 2 (Algorithm | Min cost | Max cost | Iterations) plus the spread."""
    algorithms = summary["algorithms"]
    s = next(iter(summary["settings"].values()))
    lines = [
        f"# Table 2, measured: {summary['scenario']}, {summary['runs']} runs per algorithm, seed {summary['seed']}",
        "",
        f"Budget: {s['particles']} particles, {s['waypoints']} waypoints, {s['iterations']} iterations, "
        f"violation model {s['violation']}. Iterations = median iterations to converge (within 0.1 % of the run's "
        f"final best), IQR in brackets. To 1 % of best = iterations to come within 1 % of the best cost of any run "
        f"({summary['best_cost_any_run']:.2f}): median over the runs that get there (how many).",
        "",
        "| Algorithm | Min cost | Max cost | Iterations | Median cost [IQR] | Mean ± std | Feasible | "
        "Median length (m) | To 1 % of best |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for name, a in algorithms.items():
        c, it, best = a["cost"], a["iterations_to_converge"], a["iterations_to_best"]
        lines.append(
            f"| {name} | {c['min']:.2f} | {c['max']:.2f} | {_fmt(it['median'], '.0f')} [{_fmt(it['q1'], '.0f')}–"
            f"{_fmt(it['q3'], '.0f')}] | {c['median']:.2f} [{c['q1']:.2f}–{c['q3']:.2f}] | {c['mean']:.2f} ± "
            f"{c['std']:.2f} | {a['feasible']}/{a['runs']} | {a['median_length']:.2f} | "
            f"{_fmt(best['median'], '.0f')} ({best['reached']}/{a['runs']}) |"
        )
    lines += ["", "Two-sided Mann–Whitney U tests:", "", "| Pair | p (final cost) | p (iterations to converge) |",
              "|---|---|---|"]
    lines += [
        f"| {t['a']} vs {t['b']} | {_fmt(t['cost']['p'], '.3g')} | {_fmt(t['iterations_to_converge']['p'], '.3g')} |"
        for t in summary["tests"]
    ]
    paper = [f"{name} {v[0]} / {v[1]} / {v[2]}" for name, v in PAPER_TABLE2.items() if name in algorithms]
    if paper:
        lines += ["", f"The paper's Table 2 (min / max cost / iterations; 100 particles × 10 waypoints × 300 iterations, "
                  f"number of runs not stated): {'; '.join(paper)}."]
    return "\n".join(lines) + "\n"


def convergence_figure(summary: dict[str, Any], records: Sequence[RunRecord], path: Path) -> None:
    """``convergence.png``: median best cost per iteration with the interquartile band, per algorithm."""
    from matplotlib.figure import Figure
    from matplotlib.ticker import FuncFormatter, LogLocator

    fig = Figure(figsize=(7.5, 4.5), layout="constrained")
    ax = fig.subplots()
    low, high = math.inf, 0.0
    for name in summary["algorithms"]:
        histories = np.array([r.history for r in records if r.algorithm == name])  # (runs, iterations)
        q1, median, q3 = np.percentile(histories, [25, 50, 75], axis=0)
        k = np.arange(1, histories.shape[1] + 1)
        (line,) = ax.plot(k, median, label=f"{name}: median of {len(histories)} runs")
        ax.fill_between(k, q1, q3, color=line.get_color(), alpha=0.25, linewidth=0, label=f"{name}: interquartile range")
        low, high = min(low, float(q1.min())), max(high, float(q3.max()))
    ax.axhline(summary["best_cost_any_run"], color="0.4", linestyle=":", linewidth=1, label="best final cost of any run")
    if low > 0 and high / low > 10:
        ax.set_yscale("log")
        plain = FuncFormatter(lambda value, _: f"{value:g}")
        ax.yaxis.set_major_formatter(plain)
        ax.yaxis.set_minor_locator(LogLocator(subs=(2, 3, 5)))
        ax.yaxis.set_minor_formatter(plain)
    ax.set_xlabel("iteration")
    ax.set_ylabel("best cost J so far (J1 in m + β2·J2 + β3·J3)")
    ax.set_title(f"Convergence on {summary['scenario']} ({summary['runs']} seeded runs per algorithm)")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend()
    fig.savefig(path, format="png", dpi=130)


def _write_histories(records: Sequence[RunRecord], path: Path) -> None:
    """``histories.npz``: per algorithm ``<name>`` (runs, iterations) best costs and ``<name>.seed`` (runs,)."""
    names = dict.fromkeys(r.algorithm for r in records)
    arrays = {}
    for name in names:
        rs = [r for r in records if r.algorithm == name]
        arrays[name] = np.array([r.history for r in rs])
        arrays[f"{name}.seed"] = np.array([r.seed for r in rs], dtype=np.uint32)
    with open(path, "wb") as f:
        np.savez(f, **arrays)
