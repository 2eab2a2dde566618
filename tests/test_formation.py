import numpy as np
import pytest

from thetaplan.formation import centroid, formation_radius, headings, rotation_matrix, uav_paths

OFFSETS = np.array([[0.0, 0.0, 2.0], [3.0, 0.0, -1.0], [-3.0, 0.0, -1.0]])  # the paper's ΔT_n


def test_rotation_matrix_is_a_rotation_and_its_inverse_is_the_transpose():
    rng = np.random.default_rng(1)
    angles = rng.uniform(-np.pi, np.pi, size=(3, 50))
    r = rotation_matrix(*angles)
    assert r.shape == (50, 3, 3)
    eye = np.broadcast_to(np.eye(3), r.shape)
    assert np.allclose(r @ np.swapaxes(r, 1, 2), eye)
    assert np.allclose(np.linalg.det(r), 1.0)
    assert np.allclose(np.linalg.inv(r), np.swapaxes(r, 1, 2))  # R_FO = R_OF⁻¹ = R_OFᵀ


def test_rotation_matrix_hand_worked_cases():
    # pure yaw ψ = 90°: x_F points along the inertial y axis
    assert np.allclose(rotation_matrix(0, 0, np.pi / 2) @ [1, 0, 0], [0, 1, 0])
    # pure pitch θ = 90°: row 3 of eq. (2) is [-sθ, cθ sφ, cθ cφ] → x maps to -z
    assert np.allclose(rotation_matrix(0, np.pi / 2, 0) @ [1, 0, 0], [0, 0, -1])
    # pure roll φ = 90°: y maps to z
    assert np.allclose(rotation_matrix(np.pi / 2, 0, 0) @ [0, 1, 0], [0, 0, 1])


def test_formation_radius_and_centroid_of_the_paper_triangle():
    assert formation_radius(OFFSETS) == pytest.approx(np.sqrt(10))
    assert np.allclose(centroid(OFFSETS), 0.0)


def test_fixed_orientation_adds_offsets_at_every_node():
    path = np.array([[40, 8, 30], [50, 50, 31], [64, 108, 34]], dtype=float)
    paths = uav_paths(path, OFFSETS, "fixed")
    assert paths.shape == (3, 3, 3)
    assert np.allclose(paths - path[None], OFFSETS[:, None, :])
    assert np.allclose(centroid(paths), path)


def test_heading_orientation_keeps_the_shape_rigid():
    path = np.array([[0, 0, 30], [10, 0, 30], [10, 10, 30], [0, 20, 31]], dtype=float)
    paths = uav_paths(path, OFFSETS, "heading")
    rel = paths - path[None]
    # the first node is exactly the offsets; every node keeps all pairwise distances and distances to the centroid
    assert np.allclose(rel[:, 0], OFFSETS)
    pair = lambda r: np.linalg.norm(r[:, None] - r[None, :], axis=-1)  # noqa: E731
    for node in range(len(path)):
        assert np.allclose(pair(rel[:, node]), pair(OFFSETS))
    # after the left turn of 90° at node 1 the offsets are turned by 90° about z
    assert np.allclose(rel[:, 1], (rotation_matrix(0, 0, np.pi / 2) @ OFFSETS.T).T)
    assert np.allclose(headings(path)[:3], [0, np.pi / 2, 3 * np.pi / 4])
