import re
import shutil
import subprocess

import numpy as np
import pytest
from PIL import Image
from typer.testing import CliRunner

from thetaplan import PlannerSettings, plan
from thetaplan.cli import app
from thetaplan.plans import make_plan
from thetaplan.plots import FIGURES, distance_along, paper_safe_radius, uav_bands, write_figures
from thetaplan.viewer import figure, positions_at, write_html

CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")
OBSTACLE_RGB = (0x8C, 0x56, 0x4B)  # the viewer's colour of obstacles that reach the altitude band


@pytest.fixture(scope="module")
def small_plan(bridge):
    return plan(bridge, particles=20, iterations=20, seed=1)


def _pixels(path):
    return np.asarray(Image.open(path).convert("RGB")).reshape(-1, 3)


def test_figures_are_written_and_not_blank(small_plan, tmp_path):
    paths = write_figures(small_plan, tmp_path)
    assert [p.name for p in paths] == [f"bridge-{name}.png" for name in FIGURES]
    for p in paths:
        with Image.open(p) as im:
            assert im.format == "PNG" and im.width >= 800 and im.height >= 400
        assert len(np.unique(_pixels(p), axis=0)) > 50, f"{p.name} is (nearly) one colour"


def test_scene_3d_is_right_handed_east_north_up(bridge):
    centroid = np.array([[40.0, 8.0, 30.0], [50.0, 8.0, 30.0], [50.0, 20.0, 30.0], [50.0, 20.0, 33.0]])
    made = make_plan(bridge, PlannerSettings(), centroid, np.zeros(1), 0, 0.0, "hand-made")
    ax = FIGURES["scene3d"](made).axes[0]
    nodes = np.array(next(line for line in ax.lines if line.get_label() == "uav1").get_data_3d()).T
    north, east, up = (nodes[i + 1] - nodes[i] for i in range(3))  # 10 m north, 12 m east, 3 m up
    assert np.cross(east, north) @ up > 0
    np.testing.assert_allclose(east, [12, 0, 0], atol=1e-9)


def test_altitude_profile_has_one_panel_per_uav_and_convergence_a_log_axis(small_plan):
    fig = FIGURES["altitude"](small_plan)
    assert len(fig.axes) == len(small_plan.uavs)
    for ax, u in zip(fig.axes, small_plan.uavs):
        np.testing.assert_allclose(ax.lines[-1].get_ydata(), u.path[:, 2])
        assert ax.get_legend().get_texts()[0].get_text() == "altitude band 28–32 m"
    assert FIGURES["convergence"](small_plan).axes[0].get_yscale() == "log"


def test_paper_safe_radius_cut_at_flight_altitude(bridge):
    r = paper_safe_radius(bridge, 30.0)
    margin = 0.5 + np.sqrt(10.0)  # r_Q + r_F of the bridge formation
    r_s = margin + np.hypot(5.0, 30.0)  # the tower: radius 5, top 40 above 30
    assert r[0] == pytest.approx(np.sqrt(r_s**2 - 30.0**2))
    assert np.isnan(r[7])  # tree of 18 m: its safe sphere does not reach 30 m


def test_distance_and_positions_along_a_path():
    path = np.array([[0, 0, 0], [3, 4, 0], [3, 4, 10]], dtype=float)
    np.testing.assert_allclose(distance_along(path), [0, 5, 15])
    np.testing.assert_allclose(positions_at(path, np.array([0, 1 / 3, 2 / 3, 1])),
                               [[0, 0, 0], [3, 4, 0], [3, 4, 5], [3, 4, 10]])


def test_viewer_animates_every_uav_to_its_target(small_plan):
    fig = figure(small_plan)
    assert len(fig.frames) > 10
    last = fig.frames[-1].data[0]
    targets = np.array([u.path[-1] for u in small_plan.uavs])
    np.testing.assert_allclose(np.c_[last.y, last.x, last.z], targets)  # NEU: plot x = east = local y
    hover = next(t for t in fig.data if t.name == "uav1").text
    assert "lat -33.87" in hover[0] and "x 40.00 m" in hover[0]


def test_show_needs_an_output(small_plan, tmp_path):
    plan_file = small_plan.write(tmp_path / "plan.json")
    result = CliRunner().invoke(app, ["show", str(plan_file)])
    assert result.exit_code == 2 and "--html" in result.output


@pytest.mark.skipif(CHROMIUM is None, reason="headless Chromium is not installed (apt-get install chromium)")
def test_html_renders_in_headless_chromium(small_plan, tmp_path):
    html = write_html(small_plan, tmp_path / "plan.html")
    text = html.read_text()
    assert not re.search(r"<script[^>]*\bsrc=", text) and len(text) > 3_000_000  # plotly.js inlined: opens offline
    flags = [CHROMIUM, "--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
             "--disable-background-networking", "--disable-component-update", "--disable-sync",
             "--virtual-time-budget=3000", "--window-size=1200,800"]
    shot = tmp_path / "shot.png"
    # The screenshot (with the console log) and the DOM dump run side by side to keep the test short.
    runs = [subprocess.Popen([*flags, f"--user-data-dir={tmp_path / name}", *extra, html.as_uri()],
                             stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
            for name, extra in (("a", ["--enable-logging=stderr", "--v=0", f"--screenshot={shot}"]),
                                ("b", ["--dump-dom"]))]
    (_, log), (dom, _) = (run.communicate(timeout=60) for run in runs)
    assert "Uncaught" not in log, log
    pixels = _pixels(shot)
    assert len(np.unique(pixels, axis=0)) > 100, "the screenshot is blank"
    assert np.sum(np.abs(pixels.astype(int) - OBSTACLE_RGB).sum(axis=1) < 60) > 1000, "no obstacle was drawn"
    assert 'class="main-svg"' in dom and "gl-container" in dom, "plotly did not render the scene"


def test_uav_bands_follow_what_the_band_applies_to(bridge):
    np.testing.assert_allclose(uav_bands(bridge), [[28, 32]] * 3)  # each UAV (the default)
    centroid = bridge.model_copy(update={"altitude": bridge.altitude.model_copy(update={"applies_to": "centroid"})})
    np.testing.assert_allclose(uav_bands(centroid), [[30, 34], [27, 31], [27, 31]])  # offsets z = 2, -1, -1
