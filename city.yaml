altitude:
  max: 35
  min: 25
axes: NEU
bounds:
  x:
  - 0
  - 1000.0
  y:
  - 0
  - 1000.0
  z:
  - 0
  - 100
formation:
  offsets:
  - - -6.0
    - -1.5
    - 0.0
  - - -3.0
    - -1.5
    - 0.0
  - - 0.0
    - -1.5
    - 0.0
  - - 3.0
    - -1.5
    - 0.0
  - - 6.0
    - -1.5
    - 0.0
  - - -6.0
    - 1.5
    - 0.0
  - - -3.0
    - 1.5
    - 0.0
  - - 0.0
    - 1.5
    - 0.0
  - - 3.0
    - 1.5
    - 0.0
  - - 6.0
    - 1.5
    - 0.0
  uav_radius: 0.5
name: city-300-10
obstacles_from:
- file: buildings.geojson
  height: height
  levels_property: building:levels
  storey_height: 3.0
origin:
  alt: 0.0
  lat: -33.87
  lon: 151.2
start:
- 25.0
- 25.0
- 30.0
target:
- 975.0
- 975.0
- 30.0
