# Urban block (benchmarks/peers.py): buildings of mixed size and height on a diagonal crossing. Some are lower than
# the altitude band (20 m tops, band 26-36 m) and can be flown over, others are tall towers to go around: the
# choice is three-dimensional, unlike the forest and the wall.
name: urban
origin: {lat: -33.87601, lon: 151.191182, alt: 0.0}  # synthetic site, placed at the bridge's origin so that its missions export
axes: NEU
bounds: {x: [0, 250], y: [0, 250], z: [0, 60]}
start: [20, 20, 30]
target: [230, 230, 30]
altitude: {min: 26, max: 36}
formation:
  offsets: [[0, 0, 2], [3, 0, -1], [-3, 0, -1]]
  uav_radius: 0.5
obstacles:
  - {center: [60, 55, 0], radius: 12, height: 55}
  - {center: [95, 100, 0], radius: 15, height: 20}
  - {center: [70, 130, 0], radius: 10, height: 50}
  - {center: [130, 85, 0], radius: 9, height: 45}
  - {center: [125, 130, 0], radius: 14, height: 58}
  - {center: [160, 160, 0], radius: 12, height: 20}
  - {center: [175, 115, 0], radius: 8, height: 50}
  - {center: [115, 180, 0], radius: 10, height: 40}
  - {center: [195, 195, 0], radius: 9, height: 52}
  - {center: [150, 215, 0], radius: 11, height: 20}
  - {center: [210, 150, 0], radius: 10, height: 45}
  - {center: [40, 100, 0], radius: 8, height: 20}
