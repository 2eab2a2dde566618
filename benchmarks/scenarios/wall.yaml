# A wall of tall cylinders across the site with one gap far from the direct line (benchmarks/peers.py).
# Deceptive: the short paths all press against the wall. At flight altitude the only way through is an 84 m lateral
# detour; the pillars' real 14 m gaps can also be crossed low, where the paper's zone is narrower, at the price of
# the altitude term (CMA-ES does that: 159 m long, 188 of altitude excess).
name: wall
origin: {lat: -33.87601, lon: 151.191182, alt: 0.0}  # synthetic site, placed at the bridge's origin so that its missions export
axes: NEU
bounds: {x: [0, 192], y: [0, 150], z: [0, 40]}
start: [60, 10, 30]
target: [60, 140, 30]
altitude: {min: 28, max: 32}
formation:
  offsets: [[0, 0, 2], [3, 0, -1], [-3, 0, -1]]
  uav_radius: 0.5
obstacles:  # 24 m apart: the paper model's ~16 m safe discs overlap; the gap is at x = 144
  - {center: [0, 75, 0], radius: 5, height: 40}
  - {center: [24, 75, 0], radius: 5, height: 40}
  - {center: [48, 75, 0], radius: 5, height: 40}
  - {center: [72, 75, 0], radius: 5, height: 40}
  - {center: [96, 75, 0], radius: 5, height: 40}
  - {center: [120, 75, 0], radius: 5, height: 40}
  - {center: [168, 75, 0], radius: 5, height: 40}
  - {center: [192, 75, 0], radius: 5, height: 40}
