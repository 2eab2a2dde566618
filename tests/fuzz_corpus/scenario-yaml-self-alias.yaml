# Paper-like bridge inspection site (paper: "Angle-Encoded Swarm Optimization for UAV Formation Path Planning").
# x north, y east, z up, metres from the south-west corner of the operation space.
name: bridge
origin: {lat: -33.87601, lon: 151.191182, alt: 0.0}
axes: NEU
bounds: {x: [0, 101], y: [0, 141], z: [0, 40]}
start: &a [40, 8, *a]
target: [64, 108, 34]
altitude: {min: 28, max: 32}
formation:
  offsets: [[0, 0, 2], [3, 0, -1], [-3, 0, -1]]
  uav_radius: 0.5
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
