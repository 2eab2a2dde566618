# A thetaplan scenario: the paper's bridge inspection site, to edit into your own.
# Plan it with `thetaplan plan site.yaml`; check an edited file first with `thetaplan validate site.yaml`.
# Lengths are metres, in a local frame whose origin is the south-west corner of the operation space.

# A short name; it names the exported files (bridge.kml, ...).
name: bridge

# Where the local frame's origin (0, 0, 0) is on Earth: WGS-84 latitude and longitude in degrees, altitude in
# metres above mean sea level. Needed by the geographic exports (missions, KML, GeoJSON); optional otherwise.
origin: {lat: -33.87601, lon: 151.191182, alt: 0.0}

# The local axes: NEU = x north, y east, z up (the paper's); ENU = x east, y north, z up.
axes: NEU

# The operation space: [min, max] along each axis. Every node of every UAV's path stays inside it.
bounds: {x: [0, 101], y: [0, 141], z: [0, 40]}

# The formation's centroid starts here and ends there: [x, y, z].
start: [40, 8, 30]
target: [64, 108, 34]

# The safe altitude band [min, max] of the flight (z, metres); leaving it costs J3.
altitude: {min: 28, max: 32}

# The formation, a rigid body: each UAV's offset [x, y, z] from the centroid (one line per UAV), and the radius
# of the sphere that holds one UAV. orientation: fixed (offsets keep their axes) or heading (they turn with the path).
formation:
  offsets: [[0, 0, 2], [3, 0, -1], [-3, 0, -1]]
  uav_radius: 0.5
  orientation: fixed

# Vertical cylinders to avoid: center [x, y, z of the base], radius, and height = the absolute z of the top.
obstacles:
  - {center: [48, 40, 0], radius: 5, height: 40}   # tower on the direct line
  - {center: [60, 78, 0], radius: 6, height: 40}   # bridge pylon on the direct line
  - {center: [18, 60, 0], radius: 4, height: 40}   # building, south
  - {center: [84, 52, 0], radius: 7, height: 40}   # building, north
  - {center: [30, 92, 0], radius: 5, height: 40}   # building, south-east
  - {center: [88, 100, 0], radius: 3, height: 38}  # light tower, north-east
  - {center: [54, 60, 0], radius: 4, height: 22}   # tree, below the flight band
  - {center: [70, 30, 0], radius: 3, height: 18}   # tree, below the flight band
  - {center: [40, 120, 0], radius: 5, height: 24}  # tree, below the flight band
  - {center: [90, 15, 0], radius: 5, height: 30}   # low building at the band's floor

# Optional planner settings; every key may be left out (the defaults are shown) and the command line overrides them.
planner:
  algorithm: graph+theta-pso+cma-polish  # corridor-seeded θ-PSO (docs/bound.md); `thetaplan plan --help` lists the others
  particles: 100            # swarm size N
  waypoints: 10             # free waypoints v between start and target
  iterations: 300
  subdivisions: 8           # segments per leg where obstacles and the altitude band are checked
  weights: {length: 1.0, violation: 1000000.0, altitude: 1.0}  # β1 (length J1), β2 (obstacles J2), β3 (band J3)
  violation: union          # obstacle model: union (paper + exact zones, certifiable), paper (the paper's inflated cylinders) or exact
  altitude_nodes: split     # J3 over the nodes of the split path (8 per leg) or over the waypoints only
  constraint: penalty       # penalty (J = β1 J1 + β2 J2 + β3 J3) or feasibility-first (colliding paths rank last)
  init: line                # first swarm: line (smooth random detours of the straight line) or uniform (the box)
  seed: 0                   # random seed: the same seed gives the same plan
  restarts: 1               # independent runs; the plan is the best collision-free one
