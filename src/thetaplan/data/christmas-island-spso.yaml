# The SPSO benchmark (Phung & Ha 2021, "Safety-enhanced UAV path planning with spherical vector-based particle swarm
# optimization"), exactly as its published code sets it up (docs/sites.md): pixel units horizontally (x = column,
# y = row of the DEM, 1-based), metres vertically; z of start, target and band above the ground; threats are
# cylinders of unlimited height; the ground is the DEM cell (round(y), round(x)), negative cells set to 0.
# Plan it with its own cost: thetaplan plan christmas-island-spso.yaml --cost spso (set below).
name: christmas-island-spso
axes: ENU  # x = column to the right; y = row, which runs south: maps drawn with y up are mirrored N–S, as SPSO's own
bounds: {x: [1, 1045], y: [1, 879], z: [0, 600]}
start: [200, 100, 150]
target: [800, 800, 150]
altitude: {min: 100, max: 200, reference: ground, applies_to: centroid}
terrain: {dem: sites/christmas-island/ChrismasTerrain.tif, frame: pixels, sampling: nearest, floor: 0}
formation:
  offsets: [[0, 0, 0]]  # one vehicle
  uav_radius: 1  # drone_size
obstacles:  # (x, y, radius); "unlimited" height: far above the bounds
  - {center: [400, 500, 0], radius: 80, height: 100000}
  - {center: [600, 200, 0], radius: 70, height: 100000}
  - {center: [500, 350, 0], radius: 80, height: 100000}
  - {center: [350, 200, 0], radius: 70, height: 100000}
  - {center: [700, 550, 0], radius: 70, height: 100000}
  - {center: [650, 750, 0], radius: 80, height: 100000}
planner: {cost: spso, waypoints: 10, particles: 500, iterations: 200}
