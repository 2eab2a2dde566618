# The SPSO benchmark's site (christmas-island-spso.yaml) in true metres, placed on Earth: the local frame is the
# DEM's own grid (EPSG:28348, GDA94 / MGA zone 48) from its lower-left corner, x east, y north; pixel p (1-based) of
# the published scenario is at x = 5·(column − ½), y = 5·(879 − row + ½). The threats keep their place, their radii
# become metres (×5); the band stays 100–200 m above the ground, which is read bilinearly, with 20 m of clearance
# required by the certificate. Exported missions fly over Christmas Island (docs/sites.md).
name: christmas-island
origin: {lat: -10.509000623527651, lon: 105.60965472577054, alt: 0}
axes: ENU
bounds: {x: [5, 5220], y: [5, 4390], z: [0, 600]}
start: [997.5, 3897.5, 150]
target: [3997.5, 397.5, 150]
altitude: {min: 100, max: 200, reference: ground}
terrain: {dem: sites/christmas-island/ChrismasTerrain.tif, frame: crs, sampling: bilinear, floor: 0, clearance: 20}
formation:
  offsets: [[0, 0, 0]]
  uav_radius: 1
obstacles:
  - {center: [1997.5, 1897.5, 0], radius: 400, height: 100000}
  - {center: [2997.5, 3397.5, 0], radius: 350, height: 100000}
  - {center: [2497.5, 2647.5, 0], radius: 400, height: 100000}
  - {center: [1747.5, 3397.5, 0], radius: 350, height: 100000}
  - {center: [3497.5, 1647.5, 0], radius: 350, height: 100000}
  - {center: [3247.5, 647.5, 0], radius: 400, height: 100000}
planner: {cost: spso, waypoints: 10}
