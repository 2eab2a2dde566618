import numpy as np

from thetaplan.encoding import HALF_PI, decode, encode, nodes_to_particles, particles_to_nodes


def test_decode_maps_angle_range_onto_bounds():
    lower, upper = np.array([0.0, -5.0]), np.array([101.0, 5.0])
    assert np.allclose(decode(np.array([-HALF_PI, -HALF_PI]), lower, upper), lower)
    assert np.allclose(decode(np.array([HALF_PI, HALF_PI]), lower, upper), upper)
    assert np.allclose(decode(np.zeros(2), lower, upper), [50.5, 0.0])
    # x = ½[(x_max − x_min) sin θ + x_max + x_min] at θ = π/6: ½[101·½ + 101] = 75.75
    assert np.isclose(decode(np.array([np.pi / 6]), lower[:1], upper[:1])[0], 75.75)


def test_encode_is_the_inverse_of_decode_and_stays_in_range():
    rng = np.random.default_rng(0)
    lower, upper = np.array([0.0, 0.0, 1.0]), np.array([101.0, 141.0, 39.0])
    theta = rng.uniform(-HALF_PI, HALF_PI, size=(200, 3))
    x = decode(theta, lower, upper)
    assert np.all((x >= lower) & (x <= upper))
    assert np.allclose(encode(x, lower, upper), theta, atol=1e-7)
    # positions outside the box encode to the end angles, never NaN
    outside = encode(np.array([[-10.0, 500.0, 20.0]]), lower, upper)
    assert np.allclose(outside[0, :2], [-HALF_PI, HALF_PI])


def test_particle_layout_is_x_then_y_then_z():
    # v = 2 waypoints: particle [x1, x2, y1, y2, z1, z2]
    x = np.array([[1.0, 2.0, 10.0, 20.0, 100.0, 200.0]])
    nodes = particles_to_nodes(x, np.array([0.0, 0.0, 0.0]), np.array([9.0, 9.0, 9.0]))
    assert nodes.shape == (1, 4, 3)
    assert np.array_equal(nodes[0], [[0, 0, 0], [1, 10, 100], [2, 20, 200], [9, 9, 9]])
    assert np.array_equal(nodes_to_particles(nodes), x)
