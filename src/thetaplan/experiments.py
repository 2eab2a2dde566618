"""Many seeded plans of several algorithms on one scenario with one budget: run them, keep them, compare them.

Seeds. Run ``i`` (0-based) of the ``j``-th algorithm given (0-based, in the order of ``--algorithms``) plans with the
integer seed ``SeedSequence(seed).spawn(A)[j].spawn(R)[i].generate_state(1)[0]`` (a uint32; A algorithms, R runs),
which is the same as ``SeedSequence(seed, spawn_key=(j, i)).generate_state(1)[0]``. It is recorded in ``runs.csv``;
``thetaplan plan --algorithm NAME --seed SEED`` with the same budget options replays that run exactly.

Runs go to a :class:`Backend` (in this process, a local process pool or a Dask cluster); every result depends only on
its seed, so all backends give the same records. Each finished run is written at once to ``DIR/runs/`` (see
:class:`CompareStore`), so an interruption loses only the runs in flight and ``--resume`` continues. The statistics
and the output files are :mod:`thetaplan.report`'s.
"""

from __future__ import annotations

import contextlib
import dataclasses
import fcntl
import functools
import json
import logging
import math
import multiprocessing
import os
import signal
import threading
import time
from abc import ABC, abstractmethod
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Iterator, Sequence

import numpy as np

from thetaplan.atomic import all_or_nothing, write_atomic, write_text_atomic
from thetaplan.errors import InputError, Interrupted, caused_by_interrupt
from thetaplan.kernels.policy import THREADS_ENV
from thetaplan.pipelines import get_pipeline
from thetaplan.planner import PlannerSettings, plan, run_seed
from thetaplan.plans import make_plan
from thetaplan.report import (
    COMPARE_FORMAT, convergence_figure, runs_csv, summarize, table2_markdown, write_histories,
)
from thetaplan.site.load import parse_scenario
from thetaplan.site.schema import Scenario

MAX_RUNS = 100_000  # seeded runs per algorithm: each gets a file; more would fill the folder before the first ends
RUN_FORMAT = "thetaplan-compare-run/2"  # /2: a run stores its centroid path, re-verified on --resume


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
            raise InputError.for_argument("algorithms", "name at least one algorithm")
        duplicates = sorted({a for a in algorithms if list(algorithms).count(a) > 1})
        if duplicates:
            raise InputError.for_argument("algorithms", f"{', '.join(duplicates)} given more than once")
        if not 1 <= runs <= MAX_RUNS:
            raise InputError.for_argument("runs", f"must be in [1, {MAX_RUNS:,}] (got {runs})")
        for name in algorithms:
            try:
                get_pipeline(name)
            except InputError as exc:
                raise InputError.for_argument("algorithms", exc.problem) from None
        try:
            settings = tuple(PlannerSettings.resolve(scenario, **{**overrides, "algorithm": name, "seed": seed,
                                                                  "restarts": 1}) for name in algorithms)
        except InputError as exc:
            if exc.field == "particles":  # --particles below an algorithm's minimum population
                raise InputError.for_argument("particles", exc.problem) from None
            raise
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
        """What a resumed compare must share with the stored one (``compare.json``)."""
        return _json_roundtrip({
            "format": COMPARE_FORMAT,
            "seed": self.seed,
            "runs": self.runs,
            "algorithms": self.algorithms,
            "settings": {s.algorithm: dataclasses.replace(s, seed=self.seed).to_dict() for s in self.settings},
            "scenario": self.scenario.model_dump(mode="json"),
        })


def remembered_options(folder: str | Path) -> dict[str, Any]:
    """The options the compare in ``folder`` was started with (empty if it has none): ``scenario`` (a
    :class:`Scenario`), ``algorithms``, ``runs``, ``seed`` and the budget (``particles``, ``waypoints``,
    ``iterations``, ``violation``), so that a resumed compare repeats them without being told."""
    store = CompareStore(folder)
    stored = store.stored_manifest()
    if stored is None:
        return {}
    try:
        first = stored["settings"][stored["algorithms"][0]]
        options = {key: first[key] for key in ("particles", "waypoints", "iterations", "violation")}
        options.update(algorithms=list(stored["algorithms"]), seed=stored["seed"], runs=stored.get("runs"),
                       scenario=parse_scenario(stored["scenario"], source=store.manifest_path))
    except (KeyError, IndexError, TypeError) as exc:
        raise InputError(store.manifest_path, None, f"not a compare manifest ({exc}); use --force to start over") from None
    return options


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
    centroid: np.ndarray | None = None  # the final centroid path (L, 3): lets a stored run be re-verified

    @property
    def key(self) -> tuple[str, int]:
        return self.algorithm, self.index

    def to_dict(self) -> dict[str, Any]:
        """JSON data; an infinite cost (a cost model that keeps infinities, e.g. ``cost: spso``) is stored as null."""
        d = dataclasses.asdict(self)
        d["history"] = self.history.tolist()
        d["centroid"] = None if self.centroid is None else self.centroid.tolist()
        return finite_json(d)

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> "RunRecord":
        fields = {f.name for f in dataclasses.fields(cls)}
        history = np.array([np.inf if h is None else h for h in d["history"]], dtype=float)
        costs = {k: np.inf for k in ("cost", "length", "violation", "altitude") if d.get(k, 0.0) is None}
        arrays = {"history": history,
                  "centroid": None if d.get("centroid") is None else np.array(d["centroid"], dtype=float)}
        return cls(**{**{k: v for k, v in d.items() if k in fields}, **costs, **arrays})


VERIFY_RTOL = 1e-9  # a stored run's cost terms must be what its stored path costs, to this relative tolerance


def verify_record(scenario: Scenario, settings: PlannerSettings, record: RunRecord) -> str | None:
    """Why ``record`` is not what its own path gives (cost terms, certificate, history), or None if it is.

    A run file can be edited (``cost: -1000``); before it enters a summary its path is costed and certified again.
    A corridor fallback's cost is its corridor path's, not the last of the history (the optimiser's, which it replaced).
    """
    if record.centroid is None or record.centroid.ndim != 2 or record.centroid.shape[1:] != (3,):
        return "it stores no centroid path to verify"
    if len(record.history) == 0:
        return "it stores no history"
    if record.status != "corridor-fallback" and not np.isclose(record.history[-1], record.cost, rtol=VERIFY_RTOL,
                                                               atol=0):
        return "its cost is not the last value of its history"
    try:
        again = make_plan(scenario, settings, record.centroid, record.history, record.evaluations,
                          record.elapsed_s, record.status)
    except (ValueError, IndexError) as exc:
        return f"its path cannot be costed ({exc})"
    for name in ("total", "length", "violation", "altitude"):
        stored = record.cost if name == "total" else getattr(record, name)
        if not np.isclose(stored, again.cost[name], rtol=VERIFY_RTOL, atol=1e-12):
            return f"its {'cost' if name == 'total' else name} {stored!r} is not its path's {again.cost[name]!r}"
    if again.feasible != record.feasible:
        return f"it says feasible: {record.feasible}, its path's certificate says {again.feasible}"
    if again.iterations_to_converge != record.iterations_to_converge:
        return "its iterations_to_converge does not follow from its history"
    return None


def run_one(scenario: Scenario, spec: RunSpec) -> RunRecord:
    """Plan ``spec`` on ``scenario`` (top level, so worker processes and Dask can call it)."""
    result = plan(scenario, spec.settings, mission=None)  # a study compares paths, not missions
    clearance = result.certificate.clearance
    return RunRecord(
        algorithm=spec.algorithm, index=spec.index, seed=spec.settings.seed,
        cost=result.cost["total"], length=result.cost["length"], violation=result.cost["violation"],
        altitude=result.cost["altitude"], feasible=result.feasible,
        clearance=clearance if math.isfinite(clearance) else None,
        iterations_to_converge=result.iterations_to_converge, evaluations=result.evaluations,
        status=result.status, elapsed_s=result.elapsed_s, history=result.history, centroid=result.centroid,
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
    """A local pool of worker processes (forkserver: safe beside the progress bar's thread).

    Workers ignore SIGINT and die with their parent (:func:`_die_with_parent`): on Ctrl-C, SIGTERM or any error this
    process terminates them at once, and if it is killed outright they go too, so none outlives the command. Each
    runs the cost kernel on one thread (``THETAPLAN_THREADS``, unless set): the pool already fills the cores.
    """

    def __init__(self, workers: int):
        self.workers = workers

    def __enter__(self):
        context = multiprocessing.get_context("forkserver")
        context.set_forkserver_preload([__name__])
        self.pool = context.Pool(self.workers, initializer=_start_worker, initargs=(os.getpid(),))
        return self

    def __exit__(self, *exc):
        if exc[0] is None:
            self.pool.close()
        else:
            self.pool.terminate()
        self.pool.join()

    def map_unordered(self, fn, items):
        return self.pool.imap_unordered(fn, items)


PARENT_POLL_S = 0.5  # how often a worker checks that the command that started it is still there


def _start_worker(parent: int) -> None:
    """Worker initializer: the cost kernel on one thread unless ``THETAPLAN_THREADS`` says otherwise, then
    :func:`_die_with_parent`."""
    os.environ.setdefault(THREADS_ENV, "1")
    _die_with_parent(parent)


def _die_with_parent(parent: int) -> None:
    """Worker initializer: ignore SIGINT (the parent handles Ctrl-C and ends the workers), and exit as soon as the
    parent is gone. Linux: the kernel sends SIGKILL when the worker's parent (the forkserver, which exits with the
    command) dies (PR_SET_PDEATHSIG); everywhere: a daemon thread polls the command's pid."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    with contextlib.suppress(OSError, AttributeError):
        import ctypes

        ctypes.CDLL(None, use_errno=True).prctl(1, signal.SIGKILL)  # PR_SET_PDEATHSIG = 1
    threading.Thread(target=_watch_parent, args=(parent,), daemon=True).start()


def _watch_parent(parent: int) -> None:
    while True:
        time.sleep(PARENT_POLL_S)
        try:
            os.kill(parent, 0)
        except ProcessLookupError:
            os._exit(1)
        except PermissionError:  # the pid was taken by another user's process: ours is gone
            os._exit(1)


class Dask(Backend):
    """A Dask cluster: ``local`` starts a :class:`distributed.LocalCluster`, else ``address`` (``tcp://HOST:PORT``)."""

    def __init__(self, address: str, workers: int | None):
        if address != "local" and "://" not in address:
            raise InputError.for_argument("dask", f"expected 'local' or a scheduler address like tcp://HOST:8786 (got {address!r})")
        self.address, self.workers = address, workers

    def __enter__(self):
        try:
            import distributed
        except ImportError:
            raise InputError.for_argument("dask", "Dask is not installed: pip install 'thetaplan[dask]'") from None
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
            raise InputError.for_argument("dask", f"cannot reach the Dask scheduler {self.address} ({exc})") from None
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


def worker_count(workers: int | None, tasks: int | None = None) -> int:
    """The local worker processes to start for ``--workers`` (default: all cores): never more than the ``tasks``
    to run nor than the cores (each run is CPU-bound: more processes would only share the cores)."""
    cores = os.cpu_count() or 1
    return max(1, min(workers or cores, cores, tasks if tasks is not None else cores))


def make_backend(workers: int | None = None, dask: str | None = None, tasks: int | None = None) -> Backend:
    """The backend for ``--workers``/``--dask``: Dask if given, else a process pool of :func:`worker_count`
    processes."""
    if dask is not None:
        return Dask(dask, workers)
    workers = worker_count(workers, tasks)
    return InProcess() if workers == 1 else ProcessPool(workers)


# --- the output folder ----------------------------------------------------------------------------------------------


def _same_file(fd: int, path: Path) -> bool:
    """Whether the open file ``fd`` is still the file at ``path``."""
    try:
        return os.fstat(fd).st_ino == os.stat(path).st_ino
    except FileNotFoundError:
        return False


class CompareStore:
    """The folder of a compare: ``compare.json`` (the settings), ``runs/`` (one JSON per finished run), the outputs."""

    OUTPUTS = ("summary.json", "runs.csv", "table2.md", "convergence.png", "histories.npz")

    def __init__(self, folder: str | Path):
        self.folder = Path(folder)
        self.manifest_path = self.folder / "compare.json"
        self.runs_dir = self.folder / "runs"

    LOCK = ".lock"

    @contextlib.contextmanager
    def locked(self) -> Iterator[None]:
        """Hold an exclusive lock on the folder (``flock`` on ``DIR/.lock``) for the whole compare: a second compare
        into the same folder is refused at once, whatever the timing. A folder made only for a refused compare is
        removed again."""
        if self.folder.exists() and not self.folder.is_dir():
            raise InputError.for_argument("out", "must be a folder, this is a file", self.folder)
        created = not self.folder.exists()
        self.folder.mkdir(parents=True, exist_ok=True)
        lock = self.folder / self.LOCK
        fd = os.open(lock, os.O_RDWR | os.O_CREAT, 0o644)
        held = refused = False
        try:
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
                held = _same_file(fd, lock)  # else: a .lock the compare before this one removed as it ended
            except BlockingIOError:
                pass
            if not held:
                raise InputError(self.folder, None, "is in use by another thetaplan compare running now: wait for "
                                 "it to end, or choose another --out")
            yield
        except InputError:
            refused = True
            raise
        finally:
            if held:  # removed while still held, so that no .lock stays behind
                lock.unlink(missing_ok=True)
            os.close(fd)
            if refused and created:
                with contextlib.suppress(OSError):
                    self.folder.rmdir()

    def run_path(self, key: tuple[str, int]) -> Path:
        return self.runs_dir / f"{key[0]}-{key[1]:04d}.json"

    def _run_files(self) -> list[Path]:
        return sorted(self.runs_dir.glob("*.json")) if self.runs_dir.is_dir() else []

    def holds_compare(self) -> bool:
        return self.manifest_path.exists() or bool(self._run_files()) or (self.folder / "summary.json").exists()

    def stored_manifest(self) -> dict[str, Any] | None:
        """The ``compare.json`` of the compare in this folder, None if there is none."""
        return _read_json(self.manifest_path) if self.manifest_path.is_file() else None

    def check(self, experiment: Experiment, resume: bool = False, force: bool = False) -> dict[tuple[str, int], RunRecord] | None:
        """Validate the folder for ``experiment`` (nothing written): the finished runs to keep, or None to start afresh.

        ``resume``: keep the finished runs; a setting that differs from the stored compare's is refused unless
        ``force`` too, which keeps the runs that still match (all of them when only the number of runs changed).
        ``force`` alone: start over.
        """
        if self.folder.exists() and not self.folder.is_dir():
            raise InputError.for_argument("out", "must be a folder, this is a file", self.folder)
        if resume and self.manifest_path.exists():
            stored, manifest = _read_json(self.manifest_path), experiment.manifest()
            if not force:
                self._check_manifest(stored, manifest)
            elif stored.get("scenario") != manifest["scenario"] or stored.get("format") != manifest["format"]:
                return None
            return self._finished_runs(experiment, drop_others=force)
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

    def _check_manifest(self, stored: dict[str, Any], manifest: dict[str, Any]) -> None:
        difference = _first_difference(stored, manifest)
        if difference is not None:
            where, was, now = difference
            raise InputError(
                self.manifest_path, where, f"the stored compare has {was!r}, this command {now!r}; drop the option "
                "to resume as stored, add --force to resume with the change, or --force without --resume to start over",
            )

    def _finished_runs(self, experiment: Experiment, drop_others: bool = False) -> dict[tuple[str, int], RunRecord]:
        """The stored runs of ``experiment``'s specs; one made with other settings is an error (or, with
        ``drop_others``, left out to be redone)."""
        done = {}
        for spec in experiment.specs():
            path = self.run_path(spec.key)
            if path.exists():
                data = _read_json(path)
                if data.get("format") != RUN_FORMAT or data.get("settings") != _json_roundtrip(spec.settings.to_dict()):
                    if drop_others:
                        continue
                    raise InputError(path, "settings", "this run was made with other settings; use --force to start over")
                try:
                    record = RunRecord.from_dict(data["record"])
                except (KeyError, TypeError, ValueError) as exc:
                    raise InputError(path, "record", f"not a finished run ({exc}); delete the file to redo it") from None
                try:
                    problem = verify_record(experiment.scenario, spec.settings, record)
                except (TypeError, ValueError) as exc:  # e.g. text where a number belongs
                    problem = f"not a finished run ({exc})"
                if problem is not None:
                    raise InputError(path, "record", f"does not verify: {problem}; delete the file to redo the run")
                done[spec.key] = record
        return done

    def save_run(self, spec: RunSpec, record: RunRecord) -> Path:
        data = {"format": RUN_FORMAT, "settings": spec.settings.to_dict(), "record": record.to_dict()}
        return write_text_atomic(self.run_path(spec.key), json.dumps(data, allow_nan=False) + "\n")

    def write_outputs(self, summary: dict[str, Any], records: Sequence[RunRecord]) -> list[Path]:
        """Write summary.json, runs.csv, table2.md, convergence.png and histories.npz: all together or none
        (:func:`thetaplan.atomic.all_or_nothing`, a Ctrl-C included)."""
        f = self.folder
        with all_or_nothing():
            return [
                write_text_atomic(f / "summary.json", json.dumps(finite_json(summary), indent=1, allow_nan=False)
                                  + "\n"),
                write_text_atomic(f / "runs.csv", runs_csv(records, summary["best_cost_any_run"])),
                write_text_atomic(f / "table2.md", table2_markdown(summary)),
                write_atomic(f / "convergence.png", lambda tmp: convergence_figure(summary, records, tmp)),
                write_atomic(f / "histories.npz", lambda tmp: write_histories(records, tmp)),
            ]


def finite_json(data: Any) -> Any:
    """``data`` with every non-finite float replaced by None (JSON has no infinity), recursively."""
    if isinstance(data, dict):
        return {k: finite_json(v) for k, v in data.items()}
    if isinstance(data, (list, tuple)):
        return [finite_json(v) for v in data]
    if isinstance(data, float) and not math.isfinite(data):
        return None
    return data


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


class CompareInterrupted(Interrupted):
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
    with store.locked():
        return _run_locked(store, experiment, backend, resume, force, progress)


def _run_locked(store, experiment, backend, resume, force, progress) -> Comparison:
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
    except BaseException as exc:  # Ctrl-C, also as numba's SystemError when it struck inside a compiled call
        if caused_by_interrupt(exc):
            raise CompareInterrupted(len(done), len(specs), store.runs_dir) from None
        raise
    records = [done[s.key] for s in specs]
    summary = summarize(experiment, records)
    return Comparison(summary, records, store.write_outputs(summary, records))
