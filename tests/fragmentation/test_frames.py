"""Pre-processor (§5.5.3, Eq. 5-5): local impact frames, speed and incidence."""
import numpy as np
import pytest

from fragmentation.frames import local_frames, to_global, to_local


def random_impacts(n, seed=0):
    rng = np.random.default_rng(seed)
    normal = rng.normal(size=(n, 3))
    normal[:, 2] = np.abs(normal[:, 2]) + 0.1
    normal /= np.linalg.norm(normal, axis=1)[:, None]
    v = rng.normal(scale=20.0, size=(n, 3))
    vn = np.einsum("ij,ij->i", v, normal)
    v -= np.where(vn > 0, 2 * vn, 0.0)[:, None] * normal      # mirror those moving away into the ground
    return v, normal


def test_frames_orthonormal_right_handed_and_aligned():
    v, normal = random_impacts(2000)
    M, speed, theta = local_frames(v, normal)
    np.testing.assert_allclose(np.einsum("nji,njk->nik", M, M), np.broadcast_to(np.eye(3), M.shape), atol=1e-12)
    np.testing.assert_allclose(np.linalg.det(M), 1.0, atol=1e-12)
    np.testing.assert_allclose(np.cross(M[:, :, 2], M[:, :, 0]), M[:, :, 1], atol=1e-12)   # Y = Z × X
    np.testing.assert_allclose(M[:, :, 2], normal, atol=1e-15)                              # Z = normal
    np.testing.assert_allclose(speed, np.linalg.norm(v, axis=1), rtol=1e-14)
    local = to_local(M, v)
    # In the local frame the impact is (V cos θ, 0, −V sin θ): X along the tangential velocity.
    t = np.radians(theta)
    np.testing.assert_allclose(local, np.column_stack([speed * np.cos(t), 0 * t, -speed * np.sin(t)]),
                               atol=1e-10)
    assert ((theta >= 0) & (theta <= 90)).all()


def test_round_trip_global_local_global():
    v, normal = random_impacts(500, seed=3)
    M, _, _ = local_frames(v, normal)
    w = np.random.default_rng(4).normal(size=(500, 10, 3))
    np.testing.assert_allclose(to_global(M, to_local(M, w)), w, atol=1e-12)
    np.testing.assert_allclose(to_local(M, to_global(M, v)), v, atol=1e-12)


def test_normal_impact_is_90_degrees():
    normal = np.array([[0.0, 0.0, 1.0], [np.sin(0.3), 0.0, np.cos(0.3)], [1.0, 0.0, 0.0]])
    M, speed, theta = local_frames(-7.0 * normal, normal)
    np.testing.assert_allclose(theta, 90.0, atol=1e-12)
    np.testing.assert_allclose(speed, 7.0)
    np.testing.assert_allclose(np.linalg.det(M), 1.0, atol=1e-12)
    np.testing.assert_allclose(np.einsum("nij,nj->ni", M.transpose(0, 2, 1), -7.0 * normal),
                               [[0, 0, -7.0]] * 3, atol=1e-12)


def test_hand_computed_drop_on_30_degree_slope():
    # A vertical drop at 10 m/s on a slope dipping 30° towards +x: θ = 60°, X_loc points down-slope.
    s, c = np.sin(np.radians(30)), np.cos(np.radians(30))
    M, speed, theta = local_frames(np.array([[0.0, 0.0, -10.0]]), np.array([[s, 0.0, c]]))
    np.testing.assert_allclose(theta, [60.0], atol=1e-12)
    np.testing.assert_allclose(M[0], [[c, 0, s], [0, 1, 0], [-s, 0, c]], atol=1e-12)


@pytest.mark.parametrize("v, n, words", [
    ([[0, 0, 1.0]], [[0, 0, 1.0]], "into the ground"),
    ([[0, 0, 0.0]], [[0, 0, 1.0]], "non-zero"),
    ([[0, 0, -1.0]], [[0, 0, 2.0]], "unit"),
    ([[0, -1.0]], [[0, 1.0]], "shape"),
])
def test_bad_vectors_are_refused(v, n, words):
    with pytest.raises(ValueError, match=words):
        local_frames(np.array(v), np.array(n))
