"""numba's cost kernels compiled ahead of time (``thetaplan compile``, :mod:`thetaplan.kernels.aot`): the JIT
kernels' costs bit for bit on every obstacle kind, the optimisers' twins bit for bit, the same plan, and a one-shot
``thetaplan plan`` that uses them without importing numba. One build (~12 s) for the module, on one worker."""

from __future__ import annotations

import json
import logging
import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from test_cost_kernel import city, random_case
from test_terrain import slope_heights, terrain_site, write_dem
from thetaplan.cli import app
from thetaplan.cost import PathCost
from thetaplan.cost_spso import SpsoCost
from thetaplan.errors import InputError
from thetaplan.kernels import aot, policy
from thetaplan.kernels.policy import numba_available, resolve_kernel
from thetaplan.planner import PlannerSettings, plan
from thetaplan.site.load import embedded_scenario_path, load_scenario

pytestmark = [
    pytest.mark.skipif(not numba_available(), reason="the ahead-of-time kernels are numba's: no numba"),
    pytest.mark.skipif(shutil.which("cc") is None, reason="numba's ahead-of-time compiler needs a C compiler"),
    pytest.mark.xdist_group("aot"),  # one build, on one worker
]
SRC = Path(__file__).resolve().parents[1] / "src"
TERMS = ("length", "violation", "altitude", "total")


@pytest.fixture(scope="module", autouse=True)
def built(tmp_path_factory):
    """The module built into a folder of this test run, and ``$THETAPLAN_AOT_DIR`` naming it."""
    folder = tmp_path_factory.mktemp("aot")
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv(aot.AOT_DIR_ENV, str(folder))
        mp.delenv(policy.KERNEL_ENV, raising=False)
        yield aot.build()


def same_terms(a, b):
    return all(np.array_equal(getattr(a, t), getattr(b, t), equal_nan=True) for t in TERMS)


@pytest.mark.parametrize("model", ["paper", "exact", "union"])
def test_aot_costs_are_the_jit_kernels_bit_for_bit(model, tmp_path):
    bridge = load_scenario(None)
    rng = np.random.default_rng(8)
    cases = [random_case(seed) for seed in (20, 21)] + [city(4)]
    cases.append((bridge, rng.uniform([0, 0, 25], [101, 141, 36], (50, 12, 3))))
    slope = terrain_site(write_dem(tmp_path / "slope.tif", slope_heights()))
    cases.append((slope, rng.uniform([0, 0, 0], [100, 100, 60], (40, 7, 3))))
    for scenario, nodes in cases:
        with np.errstate(all="ignore"):
            compiled = PathCost(scenario, violation=model, kernel="aot").terms(nodes)
            jit = PathCost(scenario, violation=model, kernel="numba").terms(nodes)
        assert same_terms(compiled, jit), scenario.name


def test_aot_spso_cost_is_the_jit_kernels_bit_for_bit():
    scenario = load_scenario(embedded_scenario_path("christmas-island-spso"))
    nodes = np.random.default_rng(2).uniform([0, 0, 50], [1000, 1000, 400], (30, 8, 3))
    a, b = SpsoCost(scenario, kernel="aot").terms(nodes), SpsoCost(scenario, kernel="numba").terms(nodes)
    assert same_terms(a, b) and np.array_equal(a.smoothness, b.smoothness)


def test_the_optimisers_twins_are_built_too_and_give_the_numpy_bits():
    """Every compiled twin of kernels/updates_numba.py is in the module (policy.twin takes it from there under
    ``aot``), and gives its NumPy twin's bits, strided inputs included."""
    from numba.core.registry import CPUDispatcher

    from test_updates_numba import swarm_inputs
    from thetaplan.encoding import decode_sine, particles_to_nodes
    from thetaplan.kernels import updates_numba
    from thetaplan.optimizers.polish import covariance_rows, move_mean, pair_ranks, polish_batch, polish_steps
    from thetaplan.optimizers.swarm import swarm_step

    twins = {name for name, f in vars(updates_numba).items() if isinstance(f, CPUDispatcher) and name[0] != "_"}
    assert twins == set(aot.UPDATE_EXPORTS) | aot.NOT_AHEAD and not aot.NOT_AHEAD & set(aot.UPDATE_EXPORTS)
    module, rng = aot.load(), np.random.default_rng(4)
    u, z = rng.uniform(0.1, 0.9, (9, 6)), rng.normal(size=(5, 6))
    wide = rng.uniform(-1, 1, (12, 18))
    cases = {
        swarm_step: swarm_inputs(rng),
        polish_batch: (rng.normal(0, 0.4, (5, 6)), rng.random(6), rng.uniform(1, 50, 6), rng.uniform(-9, 9, 6),
                       np.empty((9, 6))),
        polish_steps: (u, rng.permutation(9)[:5], rng.random(6), 0.03, z),
        pair_ranks: (rng.choice([1.0, 2.0, np.inf], 9), 5),
        move_mean: (wide[0, ::3], 0.2, wide[1, ::3], wide[2, ::3], 0.7, 0.4, wide[3, ::3]),
        covariance_rows: (wide[:5, ::3], rng.random(6), 0.8, 0.1, wide[5, ::3], rng.random(2), rng.random(6), 3,
                          np.empty((6, 6)), np.empty((6, 6)).T, rng.random((6, 6)), 0.9),
        decode_sine: (wide[:, ::2], -np.ones(9), np.ones(9) * 3),
        particles_to_nodes: (wide[::2], np.array([1.0, 2, 3]), np.array([4.0, 5, 6])),
    }
    for function, args in cases.items():  # each on its own strided copies: the in-place ones change theirs
        given, taken = [[_strided_copy(a) for a in args] for _ in range(2)]
        expected, got = function(*given), getattr(module, function.__name__)(*taken)
        expected = [*(expected if isinstance(expected, tuple) else [expected]), *given]
        got = [*(got if isinstance(got, tuple) else [got]), *taken]
        for a, b in zip(expected, got):
            assert np.array_equal(a, b), function.__name__


def _strided_copy(a):
    """A copy of array ``a`` whose last axis is strided (every other element of a larger array); not an array: ``a``."""
    if not isinstance(a, np.ndarray):
        return a
    copy = np.empty((*a.shape, 2), dtype=a.dtype)[..., 0]
    copy[...] = a
    return copy


def test_a_plan_with_aot_kernels_is_the_numba_plan(monkeypatch):
    bridge = load_scenario(None)
    made = {}
    for kernel in ("aot", "numba"):
        monkeypatch.setenv(policy.KERNEL_ENV, kernel)
        made[kernel] = plan(bridge, PlannerSettings.resolve(bridge, seed=3, iterations=40), mission=None)
    assert made["aot"].cost == made["numba"].cost
    assert np.array_equal(made["aot"].centroid, made["numba"].centroid)


def test_a_one_shot_plan_uses_them_without_importing_numba(tmp_path):
    out = tmp_path / "plan.json"
    probe = ("import sys, os, json, atexit\nsys.argv = ['thetaplan', 'plan', '-q', '-o', %r]\n"
             "atexit.register(lambda: print(json.dumps([os.environ.get('THETAPLAN_KERNEL'), 'numba' in sys.modules])))\n"
             "from thetaplan.cli import main\nmain()") % str(out)
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(SRC), os.environ.get("PYTHONPATH", "")])}
    done = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, env=env, check=True)
    assert json.loads(done.stdout.strip().splitlines()[-1]) == ["aot", False]
    assert json.loads(out.read_text())["feasible"] is True


def test_unbuilt_or_stale_kernels_are_never_loaded(monkeypatch, tmp_path, built, caplog):
    monkeypatch.setenv(aot.AOT_DIR_ENV, str(tmp_path))  # nothing built here
    assert aot.load() is None
    with pytest.raises(InputError, match="kernel: the aot kernel is not built for this installation: run thetaplan compile"):
        resolve_kernel("aot")
    policy.choose_for_one_run(0.0)
    assert os.environ.get(policy.KERNEL_ENV) == "numpy"  # short: NumPy, as without the build
    assert not aot.outdated()
    (tmp_path / f"aot-{aot.key()}").mkdir()  # our own key's folder, empty: not built, and not outdated either
    assert not aot.outdated() and aot.load() is None
    (tmp_path / "aot-0123456789abcdef0123").mkdir()  # built before a kernel source, a version or the CPU changed
    monkeypatch.delenv(policy.KERNEL_ENV)
    with caplog.at_level(logging.WARNING, logger="thetaplan.kernels.policy"):
        policy.choose_for_one_run(0.0)
    assert caplog.messages == ["the kernels compiled ahead of time are for another version or machine: run "
                               "thetaplan compile"]
    # the key covers the kernels' sources and the machine: another CPU (or source) is another module
    monkeypatch.setattr(aot, "_cpu", lambda: b"another cpu")
    assert aot.key.__wrapped__() != aot.key()
    assert built.parent.name == f"aot-{aot.key()}"


def test_a_read_only_package_keeps_the_module_in_the_users_cache(monkeypatch, tmp_path):
    monkeypatch.delenv(aot.AOT_DIR_ENV)
    monkeypatch.delenv("THETAPLAN_CACHE", raising=False)
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path))
    own = Path(aot.__file__).parent / "__pycache__"
    monkeypatch.setattr(aot.os, "access", lambda path, mode: Path(path) not in (own, own.parent))
    assert aot.folder() == tmp_path / "thetaplan" / "kernels"


def test_a_build_removes_the_builds_for_other_keys(tmp_path):
    ours = tmp_path / "aot-aaaaaaaaaaaaaaaaaaaa" / "module.so"
    ours.parent.mkdir()
    ours.write_bytes(b"")
    for stale in ("aot-0123456789abcdef0123", "aot-ffffffffffffffffffff"):
        (tmp_path / stale).mkdir()
        (tmp_path / stale / "old.so").write_bytes(b"")
    (tmp_path / "other-file").write_bytes(b"")  # not a build: left alone
    aot.remove_other_builds(ours)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["aot-aaaaaaaaaaaaaaaaaaaa", "other-file"]
    assert ours.exists()


def test_compile_prints_the_module_and_builds_it_once(built):
    mtime = built.stat().st_mtime_ns
    result = CliRunner().invoke(app, ["compile"])
    assert result.exit_code == 0, result.output
    assert result.output.strip().splitlines()[-1] == str(built)
    assert built.stat().st_mtime_ns == mtime  # found, not rebuilt


def test_compile_into_a_folder_it_cannot_write_is_an_input_error(monkeypatch, tmp_path):
    blocker = tmp_path / "a-file"
    blocker.write_text("")
    monkeypatch.setenv(aot.AOT_DIR_ENV, str(blocker / "kernels"))
    result = CliRunner().invoke(app, ["compile"])
    assert result.exit_code == 2
    assert result.output.strip().startswith(f"error: {aot.AOT_DIR_ENV}: cannot keep the compiled kernels in "
                                            f"{blocker / 'kernels'}: ")
