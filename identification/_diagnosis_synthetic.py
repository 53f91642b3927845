"""Synthetic stand-in recordings with one concealed effect (for tests, the benchmark, the reproduce stage).

Not measurements: random modal structures, a shaker-like band-limited force at
one DOF (broadband or stepped-amplitude), a truth model = the given linear ROM
plus one extra force law (or none, for controls), simulated at 4 substeps with
sharper surrogates than the diagnosis uses, and white measurement noise.
"""

from __future__ import annotations

from typing import cast

import numpy as np
from scipy import signal

import rom

from ._augmented import simulate_augmented
from ._diagnosis_candidates import FITTED_LAWS, dof_scales

TRUTH_SUBSTEPS = 4


def random_structure(rng, n_modes: int, n_dofs: int | None = None) -> rom.ModalROM:
    """Random linear modal ROM: f1 in 2-5 Hz, ratio 1.6-2.6 between modes, zeta 1-4 %."""
    n_dofs = n_dofs or max(n_modes + 1, 2)
    f = [rng.uniform(2.0, 5.0)]
    for _ in range(n_modes - 1):
        f.append(f[-1] * rng.uniform(1.6, 2.6))
    phi = rng.normal(size=(n_dofs, n_modes)) * 0.3
    dofs = [f"s{i + 1:02d}:z" for i in range(n_dofs)]
    return rom.ModalROM(2 * np.pi * np.asarray(f), rng.uniform(0.01, 0.04, n_modes), phi, dofs,
                        meta={"source": "synthetic stand-in structure (random modes)"})


def sample_step(model) -> float:
    """dt with the top mode at 1/10 of the sampling rate."""
    return 1.0 / (10.0 * float(np.max(np.asarray(model.frequencies_hz))))


def excitation(rng, model, n_samples: int, dt: float, kind: str = "broadband", input_dof=None,
               amplitude: float = 1.0) -> np.ndarray:
    """Band-limited random force (N) at one DOF; ``stepped`` has 4 blocks at 0.25, 0.5, 1, 1.5 x."""
    nyq = 0.5 / dt
    f_top = float(np.max(np.asarray(model.frequencies_hz)))
    # scipy is unannotated: butter's default output is (b, a), lfilter without zi returns the filtered signal
    b, a = cast(tuple[np.ndarray, np.ndarray], signal.butter(4, min(1.5 * f_top, 0.4 * nyq) / nyq))
    u = cast(np.ndarray, signal.lfilter(b, a, rng.normal(size=n_samples)))
    u = u / np.std(u) * amplitude
    if kind == "stepped":
        u = u * np.repeat([0.25, 0.5, 1.0, 1.5], int(np.ceil(n_samples / 4)))[:n_samples]
    elif kind != "broadband":
        raise ValueError(f"kind must be 'broadband' or 'stepped', got {kind!r}")
    u[:8] *= np.linspace(0, 1, 8)  # start from rest without a jump
    forces = np.zeros((n_samples, model.n_dofs))
    forces[:, model.dof_index(input_dof or model.dofs[0])] = u
    return forces


def draw_parameters(rng, law: str, s: dict) -> dict:
    """Effect sizes relative to the DOF's stiffness, mass and linear response amplitude."""
    sign = rng.choice([-1.0, 1.0])
    return {
        "linear_stiffness": lambda: {"k": sign * rng.uniform(0.1, 0.4) * s["k_eff"]},
        "viscous_damping": lambda: {"c": rng.uniform(0.03, 0.1) * s["c_eff"]},
        "quadratic_stiffness": lambda: {"k2": sign * rng.uniform(0.1, 0.3) * s["k_eff"] / s["y_max"]},
        "cubic_stiffness": lambda: {"k3": rng.uniform(0.1, 0.4) * s["k_eff"] / s["y_max"] ** 2},
        "coulomb_friction": lambda: {"force": rng.uniform(0.05, 0.15) * s["k_eff"] * s["y_rms"]},
        "quadratic_damping": lambda: {"c2": rng.uniform(0.05, 0.2) * s["c_eff"] / s["v_max"]},
        "bilinear_stiffness": lambda: {"gap": rng.uniform(0.3, 0.6) * s["y_max"],
                                       "k_contact": rng.uniform(0.5, 2.0) * s["k_eff"]},
        "mass_change": lambda: {"m": sign * rng.uniform(0.1, 0.4) * s["m_eff"]},
        "bouc_wen": lambda: _bouc_wen_parameters(rng, s),
    }[law]()


def _bouc_wen_parameters(rng, s: dict) -> dict:
    """A hysteretic joint: initial stiffness 0.3-0.8 k_eff, alpha 0.1-0.4, yield displacement 0.15-0.4 y_max."""
    z_u = rng.uniform(0.15, 0.4) * s["y_max"]
    r = rng.uniform(0.5, 0.8)  # beta / (beta + gamma)
    return {"k": rng.uniform(0.3, 0.8) * s["k_eff"], "alpha": rng.uniform(0.1, 0.4), "beta": r / z_u,
            "gamma": (1 - r) / z_u}


def truth_smoothing(law: str, s: dict) -> float:
    if law == "coulomb_friction":
        return 0.002 * s["v_rms"]
    if law == "bilinear_stiffness":
        return 0.002 * s["y_max"]
    return 0.0


def concealed_case(seed: int, law: str, n_modes: int | None = None, n_samples: int = 6000,
                   noise: float | None = None, dof=None, parameters=None, single: bool = False,
                   dof_index: int | None = None, second: str | None = None, second_parameters=None,
                   measured: str = "y"):
    """One synthetic case: the given (linear) model, the truth with one effect, recordings.

    Returns a dict with ``model``, ``truth`` (AugmentedROM), ``train`` (stepped +
    broadband recordings), ``validation`` (a stepped recording), ``law``, ``dof``,
    ``parameters``, ``noise``.  ``law="none"`` makes a control (truth = model).
    ``single``: one stepped training recording and a quarter-length held-out one.
    ``dof_index``: put the effect at ``model.dofs[dof_index % n_dofs]`` (else a random DOF).
    ``second``: a second law at another DOF (``second_dof`` in the result).
    ``measured``: the recorded quantities at every DOF, any of "y", "v", "a" ("a": accelerometers only),
    each channel with its own noise (``noise`` x its RMS).
    """
    if law != "none" and law not in FITTED_LAWS:
        raise ValueError(f"law must be 'none' or one of {FITTED_LAWS}, got {law!r}")
    if second is not None and (second not in FITTED_LAWS or law == "none"):
        raise ValueError(f"second must be one of {FITTED_LAWS} (and law not 'none'), got {second!r}")
    if not measured or set(measured) - set("yva"):
        raise ValueError(f"measured must be made of 'y', 'v', 'a', got {measured!r}")
    rng = np.random.default_rng(seed)
    n_modes = n_modes or int(rng.integers(1, 5))
    model = random_structure(rng, n_modes)
    dt = sample_step(model)
    noise = float(rng.uniform(0.005, 0.02)) if noise is None else float(noise)
    kinds = [("stepped", n_samples), ("broadband", n_samples // 2), ("stepped", n_samples // 2)]
    if single:  # one training recording of n_samples, one held-out of n_samples / 4
        kinds = [("stepped", n_samples), ("stepped", n_samples // 4)]
    forces = [excitation(rng, model, n, dt, k) for k, n in kinds]
    if dof is None and dof_index is not None:
        dof = model.dofs[int(dof_index) % model.n_dofs]
    dof = dof or str(rng.choice(model.dofs))
    lin = [simulate_augmented(model, f, dt) for f in forces[:1]]
    scales = dof_scales(model, [np.asarray(r.y) for r in lin], [np.asarray(r.v @ model.phi.T) for r in lin])[dof]
    second_dof = None
    if law == "none":
        truth = rom.AugmentedROM(model)
        parameters = {}
    else:
        parameters = {k: float(v) for k, v in (parameters or draw_parameters(rng, law, scales)).items()}
        effects = [rom.ExtraForce(law, dof, smoothing=truth_smoothing(law, scales), **parameters)]
        second_dof = None
        if second is not None:
            others = [d for d in model.dofs if d != dof]
            second_dof = str(rng.choice(others))
            s2 = dof_scales(model, [np.asarray(r.y) for r in lin], [np.asarray(r.v @ model.phi.T) for r in lin])[
                second_dof
            ]
            second_parameters = {
                k: float(v) for k, v in (second_parameters or draw_parameters(rng, second, s2)).items()
            }
            effects.append(rom.ExtraForce(second, second_dof, smoothing=truth_smoothing(second, s2),
                                          **second_parameters))
        truth = rom.AugmentedROM(model, effects)
    recs = []
    what = f"{law}{'' if law == 'none' else ' at ' + dof}" + (f" and {second} at {second_dof}" if second else "")
    for (kind, _), f in zip(kinds, forces):
        resp = simulate_augmented(truth, f, dt, substeps=TRUTH_SUBSTEPS)
        chans = {"y": np.asarray(resp.y), "v": np.asarray(resp.v @ model.phi.T), "a": np.asarray(resp.a)}
        groups = {}
        for q in "yva":
            if q in measured:
                x = chans[q]
                x = x + rng.normal(size=x.shape) * noise * np.std(x, axis=0)
                groups[q] = {d: x[:, i] for i, d in enumerate(model.dofs)}
        t = np.arange(f.shape[0]) * dt
        recs.append(rom.Recording(
            t, inputs={model.dofs[0]: f[:, 0]}, outputs=groups.get("y", {}), velocities=groups.get("v", {}),
            accelerations=groups.get("a", {}),
            comments=[f"synthetic stand-in recording ({kind} excitation, measured {measured}), concealed "
                      f"effect: {what}, noise {100 * noise:.2g} %"]))
    n_train = 1 if single else 2
    return {"model": model, "truth": truth, "train": recs[:n_train], "validation": recs[n_train:], "law": law,
            "dof": None if law == "none" else dof, "parameters": parameters, "noise": noise, "dt": dt,
            "n_modes": n_modes, "scales": scales, "second": second, "second_dof": second_dof,
            "second_parameters": second_parameters if second else {}, "measured": measured}


def hysteretic_case(seed: int, n_modes: int = 2, n_samples: int = 3000, noise: float | None = None,
                    strength: float = 0.5, yield_fraction: float = 0.3, measured: str = "y"):
    """A Bouc-Wen hysteretic joint at one DOF, simulated independently of the diagnosis.

    f = -k_h z, z' = v - beta (|v| z + v |z|) (n = 1, A = 1, beta = gamma), so z saturates
    at z_max = 1 / (2 beta): the vocabulary's ``bouc_wen`` with k = k_h, alpha = 0,
    beta = gamma (outside the vocabulary when diagnosed with ``bouc_wen`` left out of
    ``laws``).  k_h = ``strength`` x the DOF's static stiffness, z_max =
    ``yield_fraction`` x its linear response amplitude.  Integrated here by classical
    RK4 on (q, q', z) at 8 steps per sample (not by the diagnosis' integrator).
    Returns the dict of :func:`concealed_case` with ``law = "bouc_wen"``.
    """
    case = concealed_case(seed, "none", n_modes=n_modes, n_samples=n_samples, noise=noise, measured=measured)
    rng = np.random.default_rng(seed + 7919)
    model = case["model"]
    dof = str(rng.choice(model.dofs))
    lin = [simulate_augmented(model, r.force_matrix(model.dofs), r.dt) for r in case["train"][:1]]
    s = dof_scales(model, [np.asarray(r.y) for r in lin], [np.asarray(r.v @ model.phi.T) for r in lin])[dof]
    k_h, z_max = strength * s["k_eff"], yield_fraction * s["y_max"]
    phi = np.asarray(model.phi)
    row = phi[model.dof_index(dof)]
    om, ze = np.asarray(model.omega), np.asarray(model.zeta)
    beta = 1.0 / (2.0 * z_max)
    l = om.size
    sub = 8

    def rhs(x, p):
        q, v, z = x[:l], x[l:2 * l], x[2 * l]
        vd = row @ v
        a = p - 2 * ze * om * v - om**2 * q - row * (k_h * z)
        return np.concatenate([v, a, [vd - beta * (abs(vd) * z + vd * abs(z))]])

    recs = []
    for rec in case["train"] + case["validation"]:
        p_all = rec.force_matrix(model.dofs) @ phi
        h = rec.dt / sub
        x = np.zeros(2 * l + 1)
        states = np.zeros((p_all.shape[0], 2 * l + 1))
        acc = np.zeros((p_all.shape[0], l))
        for k in range(1, p_all.shape[0]):
            for j in range(sub):
                pa, pm, pb = (p_all[k - 1] + (f / sub) * (p_all[k] - p_all[k - 1]) for f in (j, j + 0.5, j + 1))
                k1 = rhs(x, pa)
                k2 = rhs(x + 0.5 * h * k1, pm)
                k3 = rhs(x + 0.5 * h * k2, pm)
                k4 = rhs(x + h * k3, pb)
                x = x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
            states[k] = x
            acc[k] = rhs(x, p_all[k])[l:2 * l]
        chans = {"y": states[:, :l] @ phi.T, "v": states[:, l:2 * l] @ phi.T, "a": acc @ phi.T}
        groups = {}
        for qk in "yva":
            if qk in measured:
                xq = chans[qk] + rng.normal(size=chans[qk].shape) * case["noise"] * np.std(chans[qk], axis=0)
                groups[qk] = {d: xq[:, i] for i, d in enumerate(model.dofs)}
        recs.append(rom.Recording(rec.t, rec.inputs, groups.get("y", {}), groups.get("v", {}), groups.get("a", {}),
                                  comments=[f"synthetic stand-in recording, concealed effect OUTSIDE the vocabulary: "
                                            f"Bouc-Wen hysteresis at {dof}, noise {100 * case['noise']:.2g} %"]))
    n_train = len(case["train"])
    case.update(law="bouc_wen", dof=dof, parameters={"k_hysteretic": k_h, "yield_displacement": z_max},
                train=recs[:n_train], validation=recs[n_train:], truth=None, scales=s)
    return case
