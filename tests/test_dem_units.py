"""Issue 20 item 6 and "also found": a DEM's CRS in feet is converted to metres, a projection whose scale over the
site departs from 1 is refused, and only regular GeoTIFF files are read (no VRT behind a .tif name)."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import rasterio
import yaml
from affine import Affine
from pyproj import Geod, Transformer
from typer.testing import CliRunner

from thetaplan.cli import app
from thetaplan.errors import InputError
from thetaplan.site.geodesy import LocalFrame
from thetaplan.site.load import parse_scenario
from thetaplan.site.terrain import SCALE_TOLERANCE, projection_scale, read_dem

US_FOOT = 1200 / 3937  # metres per US survey foot (EPSG:2227's unit)
GEOD = Geod(ellps="WGS84")
runner = CliRunner()


def write_dem(path: Path, crs: str, west: float, north: float, pixel: float, heights: np.ndarray) -> Path:
    heights = np.asarray(heights, dtype=np.float32)
    with rasterio.open(path, "w", driver="GTiff", height=heights.shape[0], width=heights.shape[1], count=1,
                       dtype="float32", crs=crs, transform=Affine.translation(west, north) @ Affine.scale(pixel, -pixel)
                       ) as dst:
        dst.write(heights, 1)
    return path


def origin_at(crs: str, east: float, north: float) -> dict:
    lon, lat = Transformer.from_crs(crs, "EPSG:4326", always_xy=True).transform(east, north)
    return {"lat": lat, "lon": lon, "alt": 0.0}


def site_data(dem: Path, origin: dict, size: float, **terrain) -> dict:
    return {
        "name": "units", "axes": "ENU", "origin": origin,
        "bounds": {"x": [0, size], "y": [0, size], "z": [0, 200]},
        "start": [2, 2, 30], "target": [size - 2, size - 2, 30],
        "altitude": {"min": 20, "max": 40, "reference": "ground"},
        "obstacles": [{"center": [size / 2, size / 2, 0], "radius": 2, "height": 150}],
        "formation": {"offsets": [[0, 0, 0]], "uav_radius": 0.5},
        "terrain": {"dem": dem.name, **terrain},
    }


# California zone 3 (ftUS): a 40 × 40 raster of 10 ft pixels, heights 10 ft + 1 ft per column
FT_WEST, FT_NORTH, FT_PIXEL = 6_000_000.0, 2_000_400.0, 10.0


@pytest.fixture
def feet_dem(tmp_path):
    heights = 10.0 + np.tile(np.arange(40.0), (40, 1))
    return write_dem(tmp_path / "feet.tif", "EPSG:2227", FT_WEST, FT_NORTH, FT_PIXEL, heights)


def feet_site(dem: Path, **terrain):
    origin = origin_at("EPSG:2227", FT_WEST, FT_NORTH - 400.0)  # the raster's lower-left corner (FT_ORIGIN)
    return parse_scenario(site_data(dem, origin, 100.0, **terrain), source=dem.parent / "site.yaml")


def test_a_dem_in_us_survey_feet_is_read_in_metres(feet_dem):
    s = feet_site(feet_dem, height_unit="us-survey-foot")
    grid = s.terrain_grid
    assert grid.unit == pytest.approx(US_FOOT, rel=1e-15)
    # 1 m east in the local frame is 1 / (10 ft × 0.3048006 m/ft) = 0.32808 pixels
    (u0, _), (u1, _) = (grid.index(np.array([x, 10.0])) for x in (10.0, 11.0))
    assert u1 - u0 == pytest.approx(1 / (FT_PIXEL * US_FOOT), rel=1e-9)
    # pixel centre (col 10) lies 105 ft = 32.004 m east of the corner; its height 20 ft = 6.096 m
    x = (10.5 * FT_PIXEL) * US_FOOT
    assert s.ground_height(np.array([x, 5 * US_FOOT * 10])) == pytest.approx(20 * US_FOOT, rel=1e-9)


def test_local_metres_over_a_feet_dem_are_metres_on_the_ground(feet_dem):
    # independent geometry: two local points 60 m apart (north-east) → lat/lon → geodesic distance, ≈ 60 m up to
    # the projection's scale (0.99994 here), where the frame before the fix put them 60 ft = 18.3 m apart
    s = feet_site(feet_dem, height_unit="us-survey-foot")
    frame = LocalFrame.of(s)
    a, b = frame.to_geodetic(np.array([[10.0, 10.0, 0.0], [10.0 + 36.0, 10.0 + 48.0, 0.0]]))
    _, _, metres = GEOD.inv(a[1], a[0], b[1], b[0])
    assert metres == pytest.approx(60.0, rel=2e-4)
    back = frame.to_local(np.array([a, b]))
    assert np.allclose(back[:, :2], [[10.0, 10.0], [46.0, 58.0]], atol=1e-6)


def test_a_feet_dem_with_no_height_unit_is_refused(feet_dem):
    with pytest.raises(InputError, match="height_unit") as err:
        feet_site(feet_dem)
    assert err.value.field == "terrain.height_unit"
    assert "feet.tif" in err.value.problem and "California" in err.value.problem


def test_feet_heights_given_in_metres_are_kept(feet_dem):
    s = feet_site(feet_dem, height_unit="metre")
    assert s.ground_height(np.array([(0.5 * FT_PIXEL) * US_FOOT, 5.0])) == pytest.approx(10.0, rel=1e-9)


def test_a_map_file_circle_lands_at_its_geodesic_distance_over_a_feet_dem(feet_dem):
    # a GeoJSON point 40 m east of the origin (by the geodesic): in the local frame its centre is 40 m from the
    # origin too, up to the projection's scale (within SCALE_TOLERANCE; 131 "m" with the grid's feet taken as
    # metres), and about east (grid east is turned from true east by the meridians' convergence, 1.2° here)
    origin = origin_at("EPSG:2227", FT_WEST, FT_NORTH - 400.0)
    lon, lat, _ = GEOD.fwd(origin["lon"], origin["lat"], 90.0, 40.0)
    (feet_dem.parent / "mast.geojson").write_text(json.dumps({"type": "Feature", "properties": {"h": 40},
                                                  "geometry": {"type": "Point", "coordinates": [lon, lat]}}))
    data = site_data(feet_dem, origin, 100.0, height_unit="us-survey-foot")
    data["obstacles_from"] = [{"file": "mast.geojson", "height": "h", "radius": 3}]
    s = parse_scenario(data, source=feet_dem.parent / "site.yaml")
    mast = s.obstacles[-1]
    assert np.hypot(mast.center[0], mast.center[1]) == pytest.approx(40.0, rel=SCALE_TOLERANCE)
    assert abs(mast.center[1]) < 40.0 * np.radians(1.5)
    assert mast.radius == 3


WM_WEST, WM_NORTH = 1_113_195.0, 8_399_838.0  # EPSG:3857 at about 10° E, 60° N: point scale 2.0


def test_web_mercator_at_60_north_is_refused_naming_the_crs_and_a_reprojection(tmp_path):
    dem = write_dem(tmp_path / "merc.tif", "EPSG:3857", WM_WEST, WM_NORTH, 10.0, np.full((10, 10), 5.0))
    data = site_data(dem, origin_at("EPSG:3857", WM_WEST + 5.0, WM_NORTH - 95.0), 50.0)
    path = tmp_path / "site.yaml"
    path.write_text(yaml.safe_dump(data))
    result = runner.invoke(app, ["validate", str(path)])
    assert result.exit_code == 2, result.output
    line = result.stderr.strip()
    assert len(line.splitlines()) == 1 and "Traceback" not in result.output
    assert "Pseudo-Mercator" in line and "gdalwarp -t_srs" in line and "terrain.dem" in line and "2" in line


def test_projection_scale_by_hand(tmp_path):
    # Web Mercator's scale is 1/cos(lat): 2.0 at 60° N; UTM 33N's on its central meridian is k0 = 0.9996
    dem = write_dem(tmp_path / "merc.tif", "EPSG:3857", WM_WEST, WM_NORTH, 10.0, np.full((10, 10), 5.0))
    grid = read_dem(dem, "crs", None, "ENU", "bilinear", None)
    lat = Transformer.from_crs("EPSG:3857", "EPSG:4326", always_xy=True).transform(WM_WEST, WM_NORTH - 100)[1]
    assert projection_scale(grid, np.array([[0.0, 0.0]])) == pytest.approx(1 / np.cos(np.radians(lat)) - 1, rel=1e-6)
    utm = write_dem(tmp_path / "utm.tif", "EPSG:32633", 500_000.0, 4_000_100.0, 10.0, np.full((10, 10), 5.0))
    grid = read_dem(utm, "crs", None, "ENU", "bilinear", None)
    k = projection_scale(grid, np.array([[0.0, 0.0]]))
    assert k == pytest.approx(4e-4, rel=1e-3) and k < SCALE_TOLERANCE


def vrt_to(tmp_path: Path, source: str) -> Path:
    """A GDAL VRT that reads ``source`` as 4 × 4 float32 heights, saved under a .tif name."""
    path = tmp_path / "dem.tif"
    path.write_text(f'<VRTDataset rasterXSize="4" rasterYSize="4"><SRS>EPSG:32633</SRS>'
                    f'<GeoTransform>500000, 10, 0, 4000100, 0, -10</GeoTransform>'
                    f'<VRTRasterBand dataType="Float32" band="1"><SimpleSource><SourceFilename relativeToVRT="0">'
                    f'{source}</SourceFilename><SourceBand>1</SourceBand></SimpleSource></VRTRasterBand></VRTDataset>')
    return path


@pytest.mark.parametrize("source", ["/dev/zero", "/etc/hostname"])
def test_a_vrt_behind_a_tif_name_is_refused(tmp_path, source):
    with pytest.raises(InputError, match="only GeoTIFF is read") as err:
        read_dem(vrt_to(tmp_path, source), "crs", None, "ENU", "bilinear", None)
    assert err.value.field == "terrain.dem"


def test_a_vrt_pointing_at_a_fifo_does_not_hang_validate(tmp_path):
    fifo = tmp_path / "pipe"
    os.mkfifo(fifo)
    dem = vrt_to(tmp_path, str(fifo))
    data = site_data(dem, None, 30.0)
    del data["origin"]
    (tmp_path / "site.yaml").write_text(yaml.safe_dump(data))
    src = Path(__file__).resolve().parents[1] / "src"
    done = subprocess.run([sys.executable, "-m", "thetaplan", "validate", str(tmp_path / "site.yaml")],
                          capture_output=True, text=True, timeout=120,
                          env={**os.environ, "PYTHONPATH": f"{src}{os.pathsep}{os.environ.get('PYTHONPATH', '')}"})
    assert done.returncode == 2, done.stderr
    assert "only GeoTIFF is read" in done.stderr and len(done.stderr.strip().splitlines()) == 1


def test_a_map_file_in_web_mercator_lands_in_ground_metres(tmp_path):
    # a square of 20 × 20 Web Mercator metres at 60° N is 10 × 10 m on the ground (scale 2.0): its local footprint,
    # in the site's aeqd frame, has an area of 100 m², not 400 (independent check: pyproj's geodesic area)
    east, north = 1_113_195.0, 8_399_738.0
    square = [[east, north], [east + 20, north], [east + 20, north + 20], [east, north + 20], [east, north]]
    to_geo = Transformer.from_crs("EPSG:3857", "EPSG:4326", always_xy=True)
    lonlat = np.array([to_geo.transform(*p) for p in square])
    geodesic, _ = GEOD.polygon_area_perimeter(lonlat[:, 0], lonlat[:, 1])
    doc = {"type": "FeatureCollection", "crs": {"type": "name", "properties": {"name": "EPSG:3857"}},
           "features": [{"type": "Feature", "properties": {"h": 30}, "geometry": {"type": "Polygon",
                                                                             "coordinates": [square]}}]}
    (tmp_path / "merc.geojson").write_text(json.dumps(doc))
    lon, lat = to_geo.transform(east - 30, north - 30)
    s = parse_scenario({
        "name": "merc", "origin": {"lat": lat, "lon": lon, "alt": 0}, "axes": "ENU",
        "bounds": {"x": [0, 60], "y": [0, 60], "z": [0, 60]}, "start": [2, 2, 40], "target": [55, 55, 40],
        "altitude": {"min": 35, "max": 45}, "formation": {"offsets": [[0, 0, 0]], "uav_radius": 0.5},
        "obstacles_from": [{"file": "merc.geojson", "height": "h"}],
    }, source=tmp_path / "site.yaml")
    area = s.footprints()[0].area
    assert abs(geodesic) == pytest.approx(100.0, rel=5e-3)  # Web Mercator is spherical: 0.3 % off the ellipsoid
    assert area == pytest.approx(abs(geodesic), rel=1e-3)
