"""Magnetic loads: potential gradient, resultants and load stiffness."""

import numpy as np
import pytest

from swimmer_fmu import magnetics as mg


@pytest.fixture
def triangle():
    rng = np.random.default_rng(1)
    X = rng.standard_normal((3, 3))
    tri = np.array([[0, 1, 2]])
    M = rng.standard_normal((1, 3))
    B = rng.standard_normal(3)
    m = mg.reference_moments(X, tri, np.array([0.7]), M)
    return X, tri, M, B, m


def test_forces_are_minus_the_gradient_of_the_potential(triangle):
    X, tri, _, B, m = triangle

    def potential(x):
        return -B @ mg.element_moments(x, tri, m)[0]

    f = mg.magnetic_forces(X, tri, m, B)
    fd = np.zeros((3, 3))
    for a in range(3):
        for i in range(3):
            d = np.zeros((3, 3))
            d[a, i] = 1e-6
            fd[a, i] = -(potential(X + d) - potential(X - d)) / 2e-6
    np.testing.assert_allclose(f, fd, atol=1e-8 * np.abs(f).max())


def test_forces_have_no_resultant_and_the_couple_m_cross_b(triangle):
    X, tri, M, B, m = triangle
    f = mg.magnetic_forces(X, tri, m, B)
    np.testing.assert_allclose(f.sum(axis=0), 0.0, atol=1e-14)
    couple = np.cross(X, f).sum(axis=0)
    # in the reference configuration the moment is V M (R = I)
    np.testing.assert_allclose(couple, np.cross(0.7 * M[0], B), rtol=1e-12)


def test_moment_follows_a_rigid_rotation(triangle):
    X, tri, M, B, m = triangle
    c, s = np.cos(0.9), np.sin(0.9)
    R = np.array([[1, 0, 0], [0, c, -s], [0, s, c]])
    np.testing.assert_allclose(mg.element_moments(X @ R.T, tri, m)[0], R @ (0.7 * M[0]),
                               rtol=1e-12)


def test_load_stiffness_matches_finite_differences_and_is_symmetric(triangle):
    X, tri, _, B, m = triangle
    K = mg.magnetic_stiffness(X, tri, m, B)[0]
    fd = np.zeros((9, 9))
    for j in range(9):
        d = np.zeros(9)
        d[j] = 1e-6
        d = d.reshape(3, 3)
        fd[:, j] = ((mg.magnetic_forces(X + d, tri, m, B)
                     - mg.magnetic_forces(X - d, tri, m, B)) / 2e-6).ravel()
    np.testing.assert_allclose(K, fd, atol=1e-8 * np.abs(K).max())
    np.testing.assert_allclose(K, K.T, atol=1e-12 * np.abs(K).max())


def test_field_vector_rotates_about_x():
    np.testing.assert_allclose(mg.field_vector(2.0, np.pi / 2), [0, 0, 2.0], atol=1e-15)


def test_the_rotating_field_integrates_its_phase_and_turns_about_x():
    f = mg.RotatingField(0.02, 0.3, -1, 50.0)
    np.testing.assert_array_equal(f.vector, mg.field_vector(0.02, 0.3))
    step = f.step(1e-3)
    assert step.phase == 0.3 + -1 * 2 * np.pi * 50.0 * 1e-3
    assert step.angle == step.phase - 0.3
    np.testing.assert_array_equal(step.vector, mg.field_vector(0.02, step.phase))
    R = step.rotation
    np.testing.assert_allclose(R @ R.T, np.eye(3), atol=1e-15)
    # the rotation of the step turns the start field onto the end field
    np.testing.assert_allclose(R @ f.vector, step.vector, rtol=0, atol=1e-16)
    np.testing.assert_array_equal(mg.rotation_x(0.0), np.eye(3))
    assert not f.is_still
    assert mg.RotatingField(0.02, 0.3, 0, 50.0).is_still
    assert mg.RotatingField(0.02, 0.3, 1, 0.0).step(1.0).angle == 0.0
