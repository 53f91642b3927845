"""rom.validity_verdict / rom.equilibrium_along_path: how far a run goes beyond the identified range and
whether its loads have an equilibrium (closed-form 1-mode cases)."""

import numpy as np

import identification
import rom


def _softening(c):
    """1 mode, k = omega^2 = 1e4, phi = 1 at wheel:z, U_nl = c q^3: force k q + 3 c q^2 (c < 0: a limit point at
    q* = -k / (6 c) carrying F* = k q* / 2 in +z)."""
    lin = rom.ModalROM([100.0], [0.02], [[1.0]], ("wheel:z",))
    model = identification.potential_model(lin, [(0, 0, 0)], [c])
    q_test = np.linspace(0.0, 0.01, 6)[:, None]  # tested: loads upward to about 100 N
    f_test = q_test * 1e4 + 3 * c * q_test**2
    return model.with_meta(validity=rom._validity.validity_range(model, q=q_test, forces=f_test, label="synthetic"))


def test_limit_point_is_found_and_reported():
    c = -1e5  # q* = 1/60, F* = 1e4 / 120 = 83.3 N
    model = _softening(c)
    f_star = 1e4 * (1e4 / (6 * 1e5)) / 2
    below = rom.equilibrium_along_path(model, np.linspace(0, 0.95 * f_star, 20)[:, None])
    above = rom.equilibrium_along_path(model, np.linspace(0, 1.05 * f_star, 20)[:, None])
    assert below["exists"] and below["min_tangent_ratio"] > 0
    # closed form: at 0.95 F* the branch from zero sits at q = q*(1 - sqrt(1 - 0.95))
    q_star = 1e4 / (6 * 1e5)
    assert np.isclose(below["q_end"][0], q_star * (1 - np.sqrt(0.05)), rtol=1e-8)
    assert not above["exists"] and above["first_failure"] is not None
    v = rom.validity_verdict(model, np.array([[0.0], [0.012]]), load_path=np.linspace(0, 1.05 * f_star, 20)[:, None])
    assert v["verdict"] == "invalid" and not v["usable"]


def test_amplitude_ratio_and_opposite_side():
    model = _softening(-1e4)  # limit point far away (F* = 833 N)
    inside = rom.validity_verdict(model, np.array([[0.0], [0.009]]))
    assert inside["verdict"] == "inside" and np.isclose(inside["max_modal_amplitude_ratio"], 0.9)
    beyond = rom.validity_verdict(model, np.array([[0.0], [0.03]]), load_path=np.array([[300.0]]))
    assert beyond["verdict"] == "extrapolated" and np.isclose(beyond["max_modal_amplitude_ratio"], 3.0)
    # the run goes to the side of zero the test never loaded
    opposite = rom.validity_verdict(model, np.array([[0.0], [-0.005]]), forces=np.array([[0.0], [-50.0]]))
    assert opposite["max_modal_amplitude_ratio"] == "inf" and opposite["load_ratio"]["wheel:z"] == "inf"
    assert opposite["verdict"] == "extrapolated"
    assert any("side of zero the test never loaded" in m for m in opposite["messages"])
    assert not any("infx" in m for m in opposite["messages"])
