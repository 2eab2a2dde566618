name: bridge
bounds: {x: [0, 101], y: [0, 141], z: [0, 40]}
start: [40, 8, 30]
target: [64, 108, 34]
altitude: {min: 28, max: 32}
formation:
  offsets: [[0, 0, 2], [3, 0, -1], [-3, 0, -1]]
obstacles:
  - &a {center: [48, 40, 0], radius: 5, height: 40}
  - &b [*a, *a, *a, *a, *a, *a, *a, *a, *a, *a]
  - &c [*b, *b, *b, *b, *b, *b, *b, *b, *b, *b]
  - &d [*c, *c, *c, *c, *c, *c, *c, *c, *c, *c]
  - &e [*d, *d, *d, *d, *d, *d, *d, *d, *d, *d]
  - &f [*e, *e, *e, *e, *e, *e, *e, *e, *e, *e]
  - &g [*f, *f, *f, *f, *f, *f, *f, *f, *f, *f]
  - [*g, *g, *g, *g, *g, *g, *g, *g, *g, *g]
