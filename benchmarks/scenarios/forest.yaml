# Dense forest: 20 tall trees in 5 staggered rows of 4 between start and target (benchmarks/peers.py).
# Under the paper's violation model each trunk blocks a disc of about 16 m radius at flight altitude: the gaps in a
# row are ~8 m wide and the rows are staggered, so every path slaloms; the direct line is blocked.
name: forest
origin: {lat: -33.87601, lon: 151.191182, alt: 0.0}  # synthetic site, placed at the bridge's origin so that its missions export
axes: NEU
bounds: {x: [0, 200], y: [0, 300], z: [0, 40]}
start: [100, 10, 30]
target: [100, 290, 30]
altitude: {min: 28, max: 32}
formation:
  offsets: [[0, 0, 2], [3, 0, -1], [-3, 0, -1]]
  uav_radius: 0.5
obstacles:
  - {center: [41.0, 63.2, 0], radius: 3.6, height: 40}
  - {center: [77.8, 58.4, 0], radius: 3.7, height: 40}
  - {center: [116.0, 62.6, 0], radius: 3.6, height: 40}
  - {center: [159.7, 58.4, 0], radius: 2.6, height: 40}
  - {center: [58.0, 104.6, 0], radius: 3.0, height: 40}
  - {center: [100.4, 109.0, 0], radius: 3.6, height: 40}
  - {center: [141.0, 108.9, 0], radius: 2.4, height: 40}
  - {center: [177.3, 105.9, 0], radius: 2.1, height: 40}
  - {center: [36.3, 150.1, 0], radius: 2.9, height: 40}
  - {center: [83.3, 151.0, 0], radius: 3.0, height: 40}
  - {center: [120.0, 148.0, 0], radius: 2.0, height: 40}
  - {center: [157.5, 151.5, 0], radius: 2.4, height: 40}
  - {center: [59.0, 191.0, 0], radius: 3.7, height: 40}
  - {center: [97.2, 193.1, 0], radius: 3.8, height: 40}
  - {center: [140.1, 197.8, 0], radius: 3.3, height: 40}
  - {center: [181.9, 191.7, 0], radius: 3.1, height: 40}
  - {center: [40.1, 243.0, 0], radius: 2.7, height: 40}
  - {center: [80.8, 236.5, 0], radius: 2.8, height: 40}
  - {center: [118.6, 237.2, 0], radius: 3.6, height: 40}
  - {center: [159.0, 243.8, 0], radius: 3.2, height: 40}
