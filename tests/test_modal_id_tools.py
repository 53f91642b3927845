"""MAC, MPC, real modes, FRF error: closed-form checks."""

import numpy as np

import identification as ident


def test_mac_properties():
    rng = np.random.default_rng(0)
    a = rng.normal(size=(8, 4))
    m = ident.mac(a)
    np.testing.assert_allclose(np.diag(m), 1)
    np.testing.assert_allclose(m, m.T)
    assert np.all((m >= 0) & (m <= 1 + 1e-12))
    # scale and complex phase invariant
    np.testing.assert_allclose(ident.mac(a, -3j * a * np.exp(0.4j)), m)
    q, _ = np.linalg.qr(a)
    np.testing.assert_allclose(ident.mac(q), np.eye(4), atol=1e-12)


def test_mpc_and_real_modes():
    rng = np.random.default_rng(1)
    phi = rng.normal(size=(9, 3))
    rotated = phi * np.exp(1j * np.array([0.3, -1.2, 2.0]))
    np.testing.assert_allclose(ident.modal_phase_collinearity(rotated), 1, atol=1e-12)
    back = ident.real_modes(rotated)
    k = np.argmax(np.abs(phi), axis=0)
    np.testing.assert_allclose(back, phi * np.sign(phi[k, range(3)]), atol=1e-12)
    # a circularly polarised (fully complex) shape has MPC 0
    v = np.array([1, 1j, -1, -1j])
    assert abs(ident.modal_phase_collinearity(v)[0]) < 1e-12


def test_frf_error():
    h = np.ones((2, 2, 10), complex)
    assert ident.frf_error(h, h) == 0
    np.testing.assert_allclose(ident.frf_error(h, 1.01 * h), 0.01)
