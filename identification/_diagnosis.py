"""Discrepancy diagnosis: where a ROM and recordings differ, what physics is missing, the repaired model.

:func:`diagnose` runs, in order:

1. Checks (DOFs of the recordings against the model, inputs present, record
   long enough for the band of interest), and -- without a model -- a linear
   baseline identified from the recordings (H1 FRF in the measured quantity:
   receptance, mobility or accelerance -> ``identify_modal``).
2. The noise floor of every channel (``noise_std``: the flat upper part of its
   spectrum), and the baseline refitted by output error over the whole record
   (output and input offsets, each record's initial state; frequencies, damping
   and input scale too for an identified baseline).  Channels may be any mix of
   y:, v: and a:; the model is compared in the measured quantity (accelerations
   from the equation of motion, nothing integrated or differentiated).  Channels
   may also sit at sensor points that are not model DOFs, when their mode-shape
   rows are given (``sensors``: the model file's ``sensors`` block or a sensor
   CSV, see ``rom._io``): the model's output there is that row times q, v, q''.
3. Localisation from several views: residual time windows, residual spectrum
   and FRF resonance shifts, residual against amplitude, and the
   Masri-Caughey restoring force at every DOF (when displacements are measured
   at every DOF; a SINDy-style regression on it proposes laws).
4. Rounds: every candidate law at every DOF that the model does not hold yet
   (a law at a DOF is chosen once; later rounds refine it in the joint fits) is
   screened as one more term (Levenberg-Marquardt THROUGH the simulation,
   whitened output error; long records on segments, chosen terms held fixed),
   the best pairs and the previous round's best unaccepted ones are then fitted
   jointly with every term chosen so far and all baseline parameters on the full
   records, ranked by BIC (parsimony; a law that reduces to a simpler one at its
   fitted parameters, a contact law with a zero gap, is replaced by the simpler
   law's fit, and dropped if the model holds that law there already).  The best
   is added if BIC prefers it AND it removes a clear share of the held-out
   misfit; rounds stop when the residual is consistent with the noise, nothing
   more is supported, or ``max_terms`` laws are in.
5. Honest limits: ``explained`` is whether the repaired model's held-out
   residual is consistent with the noise (``residual_over_noise``); if not, where
   the rest lies (channel, DOF, time windows, bands, amplitude range), how large
   it is, and its shape over displacement and velocity (``unexplained.png``).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

import rom

from . import _diagnosis_candidates as cand
from . import _diagnosis_views as views
from ._uff import read_recording_any

FORMAT = "diagnosis/1"


@dataclass
class Thresholds:
    """Significance rules (chosen for zero false alarms on the concealed-effect benchmark).

    excess: baseline whitened mean square (1 = noise only) above which a mismatch is significant.
    min_gain: relative validation-NRMSE reduction a candidate must bring.
    min_chi2_drop: validation chi^2 drop per sample (in noise variances) it must bring.
    min_delta_bic: BIC reduction on the training recordings it must bring (against the model so far).
    explained_excess: the repaired model's held-out whitened mean square at or under which its
        residual counts as consistent with the noise (``explained: true``).
    min_cycles: cycles of the model's lowest mode each recording must span.  A drop-test record
        (one compression of the rig) holds less than one cycle of the mass's bounce mode: lower it
        for such transient recordings (their comparison is in the time domain all the same).
    """

    excess: float = 1.5
    min_gain: float = 0.1
    min_chi2_drop: float = 0.25
    min_delta_bic: float = 10.0
    explained_excess: float = 1.5  # final whitened mean square (validation) at or under which the residual is noise
    min_cycles: float = 10.0  # cycles of the lowest model mode a recording must span (check_recordings)


@dataclass
class Diagnosis:
    """Result of :func:`diagnose` (see ``to_dict`` for the ``diagnosis/1`` JSON)."""

    baseline: rom.ModalROM
    baseline_source: str
    noise_sigma: dict
    noise_floor: float
    baseline_fit: cand.CandidateFit
    mismatch: dict
    candidates: list  # all CandidateFit, ranked best first
    missing_physics: list  # significant ones (may be empty)
    augmented: rom.AugmentedROM
    augmented_fit: cand.CandidateFit
    views: dict = field(default_factory=dict)
    timings: dict = field(default_factory=dict)
    recordings: list = field(default_factory=list)
    validation: list = field(default_factory=list)
    synthetic: bool = False
    explained: bool = True
    residual_over_noise: float = float("nan")
    unexplained: dict = field(default_factory=dict)
    rounds: list = field(default_factory=list)
    alternatives: list = field(default_factory=list)
    channels: list = field(default_factory=list)
    sensors: list = field(default_factory=list)  # channel points that are not model DOFs (rows given)

    @property
    def significant(self) -> bool:
        return bool(self.missing_physics)

    @property
    def named(self) -> str:
        return self.missing_physics[0].name if self.missing_physics else "none"

    def to_dict(self) -> dict:
        def fin(x):
            return None if x is None or not np.isfinite(x) else float(x)

        mp = []
        prev = self.baseline_fit
        for c in self.missing_physics:
            mp.append({"name": c.name, "dof": c.dof, "parameters": _final_parameters(self.augmented, c),
                       "evidence": self._evidence(c, prev), "nrmse_validation": fin(c.nrmse_validation),
                       "bic_minus_previous": fin(c.bic - prev.bic),
                       **({"reduced_from": c.reduced_from} if c.reduced_from else {})})
            prev = c
        a = self.augmented_fit
        return {
            "format": FORMAT,
            "baseline": {"nrmse_train": fin(self.baseline_fit.nrmse_train),
                         "nrmse_validation": fin(self.baseline_fit.nrmse_validation),
                         "source": self.baseline_source},
            "noise_floor": fin(self.noise_floor),
            "mismatch": self.mismatch,
            "missing_physics": mp,
            "augmented": {"nrmse_train": fin(a.nrmse_train), "nrmse_validation": fin(a.nrmse_validation),
                          "residual_over_noise_train": fin(a.residual_over_noise_train),
                          "residual_over_noise_validation": fin(a.residual_over_noise_validation),
                          "extra_forces": [e.to_dict() for e in self.augmented.extra_forces],
                          "input_scale": fin(a.input_scale),
                          "output_offsets": dict(zip(self.channels, a.output_offsets or [])),
                          "fit": "joint output error over the whole training records: every law, the output "
                                 "and input offsets, each record's initial state"
                                 + (", frequencies, damping, input scale" if a.linear_theta is not None else "")},
            "explained": bool(self.explained),
            "residual_over_noise": fin(self.residual_over_noise),
            "unexplained": _jsonable(self.unexplained),
            "information_criterion": "BIC (ranking and selection); AICc reported",
            "rounds": _jsonable(self.rounds),
            "alternatives": _jsonable(self.alternatives),
            "channels": self.channels,
            "sensors": list(self.sensors),
            "candidates": [c.to_dict() for c in self.candidates],
            "noise_sigma": self.noise_sigma,
            "timings_s": self.timings,
            "meta": {"synthetic_data": self.synthetic,
                     "note": "NRMSE = sqrt(sum sq error)/sqrt(sum sq recording), pooled over the channels of "
                             "each measured quantity (y:, v:, a:), quantities averaged in the square; free run "
                             "from the fitted initial state; residual_over_noise = RMS of the whitened "
                             "residual (1 = noise only), on the validation recordings when given"},
        }

    def _evidence(self, c, prev=None) -> str:
        b = prev or self.baseline_fit
        parts = [f"validation NRMSE {b.nrmse_validation:.4g} -> {c.nrmse_validation:.4g}",
                 f"BIC {c.bic - b.bic:+.4g} vs {'baseline' if b is self.baseline_fit else 'the laws before'}"]
        if c.reduced_from:
            parts.append(f"reported as the simpler law {c.name} ({c.reduced_from} reduces to it at its fitted "
                         f"parameters)")
        rf = self.views.get("restoring_force_explained", {})
        if c.dof in rf:
            parts.append(f"restoring-force share at {c.dof}: {rf[c.dof]:.2f}")
        sindy = self.views.get("sindy", [])
        if sindy:
            parts.append("SINDy proposal: " + ", ".join(f"{n} {s:.2f}" for n, s in sindy[:3]))
        return "; ".join(parts)

    def report(self) -> str:
        d = self.to_dict()
        lines = ["# Discrepancy diagnosis", ""]
        if self.synthetic:
            lines += ["*Recordings are synthetic stand-ins (virtual test data), not measurements.*", ""]
        lines += [f"Baseline: {self.baseline_source}; {self.baseline.n_modes} modes at "
                  f"{', '.join(f'{f:.3g}' for f in np.asarray(self.baseline.frequencies_hz))} Hz.",
                  "",
                  "| | NRMSE train | NRMSE validation |", "|---|---|---|",
                  f"| noise floor | {self.noise_floor:.4g} | |",
                  f"| baseline | {d['baseline']['nrmse_train']:.4g} | {_fmt(d['baseline']['nrmse_validation'])} |",
                  f"| augmented | {d['augmented']['nrmse_train']:.4g} | {_fmt(d['augmented']['nrmse_validation'])} |",
                  f"| residual over noise (augmented) | {self.residual_over_noise:.3g} | explained: {self.explained} |",
                  "", "## Mismatch", "", self.mismatch["summary"], ""]
        m = self.mismatch
        lines += [f"- DOF: {m['dof']}", f"- time windows (s): {_short(m['windows_s'])}",
                  f"- frequency bands (Hz): {_short(m['bands_hz'])}",
                  f"- amplitude range (m): {m['amplitude_range']}", ""]
        lines += ["## Missing physics", ""]
        if not self.missing_physics:
            lines += ["Nothing significant is missing: the baseline already fits to the noise floor, or no "
                      "candidate law improves the held-out fit significantly.", ""]
        else:
            for i, c in enumerate(d["missing_physics"], 1):
                ps = ", ".join(f"{k} = {v:.4g}" for k, v in c["parameters"].items())
                lines.append(f"{i}. **{c['name']}** at `{c['dof']}` ({ps}): {c['evidence']}")
            lines.append("")
        ron = self.residual_over_noise
        if self.explained:
            lines += [
                f"The repaired model's residual is consistent with the noise ({ron:.3g} x the noise floor, "
                f"RMS of the whitened residual; threshold {d['unexplained'].get('threshold_over_noise', 0):.3g}).",
                "",
            ]
        else:
            u = self.unexplained
            per = ", ".join(f"{k} {v:.3g}" for k, v in u.get("residual_over_noise_per_channel", {}).items())
            lines += ["## Unexplained", "",
                      f"**Not fully explained**: after the repair the residual is {ron:.3g} x the noise floor "
                      f"(threshold {u.get('threshold_over_noise', float('nan')):.3g}); "
                      f"{100 * u.get('share_of_residual_above_noise', 0):.0f} % of the residual energy is above the "
                      f"noise, an NRMSE of {u.get('nrmse_above_noise', float('nan')):.3g} beyond the floor.", "",
                      f"- channel with the largest residual: {u.get('worst_channel')} (per channel, x noise: {per})",
                      f"- time windows (s): {_short(u.get('windows_s'))}",
                      f"- frequency bands (Hz): {_short(u.get('bands_hz'))}",
                      f"- amplitude range ({u.get('amplitude_quantity')} at {u.get('dof')}): "
                      f"{u.get('amplitude_range')}",
                      "- shape: `unexplained.png`, the residual binned over displacement and velocity of the "
                      "repaired model at that DOF (a restoring-force surface of what is missing; loops or a "
                      "velocity-sign split point to hysteresis or friction outside the vocabulary)", ""]
        lines += ["## Candidates of the first round (ranked by BIC)", "",
                  "| law | DOF | parameters | NRMSE val | BIC - baseline |", "|---|---|---|---|---|"]
        for c in self.candidates[:20]:
            ps = ", ".join(f"{k}={v:.3g}" for k, v in c.parameters.items())
            lines.append(
                f"| {c.name} | {c.dof} | {ps} | {c.nrmse_validation:.4g} | {c.bic - self.baseline_fit.bic:+.4g} |"
            )
        if len(self.rounds) > 1:
            lines += ["", "## Later rounds", ""]
            for r in self.rounds[1:]:
                acc = r["accepted"]
                alt = ", ".join(f"{a['name']} at {a['dof']} (BIC {a['bic_minus_current']:+.3g})"
                                for a in r["alternatives"][:4])
                lines.append(
                    f"- round {r['round']}: {'+ ' + acc['name'] + ' at ' + acc['dof'] if acc else 'nothing added'}"
                    f"; alternatives: {alt or 'none'}"
                )
        lines += ["", f"Timings (s): {self.timings}", ""]
        return "\n".join(lines)

    def plots(self):
        """Matplotlib figures: name -> Figure (see :mod:`identification._diagnosis_plots`)."""
        from ._diagnosis_plots import diagnosis_figures

        return diagnosis_figures(self)


def _final_parameters(augmented, c):
    """A chosen term's parameters in the repaired model (they move as later laws join the joint fit)."""
    for e in augmented.extra_forces:
        if (e.law, e.dof) == (c.name, c.dof):
            return e.parameters
    return dict(c.parameters)


def _jsonable(x):
    if isinstance(x, dict):
        return {str(k): _jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_jsonable(v) for v in x]
    if isinstance(x, np.ndarray):
        return _jsonable(x.tolist())
    if isinstance(x, (np.floating, float)):
        return float(x) if np.isfinite(x) else None
    if isinstance(x, np.integer):
        return int(x)
    return x


def _fmt(x):
    return "n/a" if x is None else f"{x:.4g}"


def _short(items, n=6):
    items = list(items or [])
    txt = ", ".join(f"[{a:.4g}, {b:.4g}]" for a, b in items[:n])
    return txt + (f" (+{len(items) - n} more)" if len(items) > n else "") if items else "none"


# ------------------------------------------------------------------ inputs
def _as_recordings(recs, name):
    if recs is None:
        return []
    if isinstance(recs, (rom.Recording, str, Path)):
        recs = [recs]
    out = []
    for r in recs:
        if isinstance(r, (str, Path)):
            r = read_recording_any(r)
        if not isinstance(r, rom.Recording):
            raise TypeError(f"{name} must hold rom.Recording objects or CSV / UFF paths, got {type(r).__name__}")
        out.append(r)
    return out


def channels_of(recording, model=None):
    """Measured channels [(kind, dof)] of a recording: y: then v: then a:, DOFs in model order."""
    order = (lambda d: model.dof_index(d)) if model is not None else (lambda d: d)
    out = []
    for kind, chans in (("y", recording.outputs), ("v", recording.velocities), ("a", recording.accelerations)):
        out += [(kind, d) for d in sorted(chans, key=order)]
    return out


def _channel_set(r):
    return sorted(f"{k}:{d}" for k, d in channels_of(r))


def check_recordings(model, recordings, name="recordings", min_cycles: float = 10.0, min_samples: int = 256,
                     sensors=()):
    """Raise ValueError with a clear message for recordings the diagnosis cannot use.

    ``sensors``: names of output points that are not model DOFs but have mode-shape
    rows (``model`` then already carries them as rows); inputs must be at model DOFs.
    """
    if not recordings:
        raise ValueError(f"{name}: at least one recording is needed")
    dt = recordings[0].dt
    outs = _channel_set(recordings[0])
    for i, r in enumerate(recordings):
        label = f"{name}[{i}]"
        if model is not None:
            points = set(model.dofs) - set(sensors)
            extra = sorted((set(r.outputs) | set(r.velocities) | set(r.accelerations)) - set(model.dofs))
            if extra:
                raise ValueError(
                    f"{label} has channels at {extra} that the model does not have: neither model DOFs "
                    f"{sorted(points)} nor sensors with a mode-shape row {sorted(sensors)}; give each such point "
                    f"its row (one value per mode) in the model file's 'sensors' block ({{\"{extra[0]}\": [...]}}) or in a sensor CSV "
                    f"(--sensors FILE: header 'name' then one column per mode)")
            bad_in = sorted(set(r.inputs) - points)
            if bad_in:
                raise ValueError(f"{label} has inputs u: at {bad_in} that the model does not have as DOFs "
                                 f"{sorted(points)}; forces must act at model DOFs")
        if not r.inputs:
            raise ValueError(f"{label} has no input channels (u:<dof>, N); the free-run simulation needs the "
                             f"recorded forces")
        if not channels_of(r):
            raise ValueError(f"{label} has no output channels (y:<dof> m, v:<dof> m/s or a:<dof> m/s^2) to "
                             f"compare with")
        if abs(r.dt - dt) > 1e-9 * dt:
            raise ValueError(f"{label} has sample step {r.dt} s, {name}[0] has {dt} s; resample to one step")
        if _channel_set(r) != outs:
            raise ValueError(f"{label} has outputs {_channel_set(r)}, {name}[0] has {outs}; use one channel set")
        if r.t.size < min_samples:
            raise ValueError(f"{label} has {r.t.size} samples; at least {min_samples} are needed for the "
                             f"noise-floor and residual spectra")
        if model is not None:
            f_low = float(np.min(np.asarray(model.frequencies_hz)))
            duration = r.t[-1] - r.t[0]
            if duration * f_low < min_cycles:
                raise ValueError(
                    f"{label} lasts {duration:.4g} s, too short for the band of interest: the lowest mode "
                    f"({f_low:.4g} Hz) needs at least {min_cycles:g} cycles = {min_cycles / f_low:.4g} s")
            f_high = float(np.max(np.asarray(model.frequencies_hz)))
            if f_high >= 0.5 / r.dt * 0.7:
                raise ValueError(
                    f"{label} is sampled at {1 / r.dt:.4g} Hz, too coarse for the band of interest: the highest "
                    f"mode ({f_high:.4g} Hz) must lie below 0.7 x Nyquist so a noise band remains above it")
    return dt


_RESPONSE = {"y": ("displacement", "outputs"), "v": ("velocity", "velocities"), "a": ("acceleration", "accelerations")}


def identify_baseline(recordings, n_modes=None, progress=print) -> rom.ModalROM:
    """Linear baseline from the recordings: H1 FRF -> identify_modal -> ROM.

    The FRF is taken in the measured quantity that covers every input DOF
    (displacement, else acceleration, else velocity: receptance, accelerance or
    mobility), so accelerometer-only recordings need no integration.
    """
    from ._frf_estimation import estimate_frf
    from ._modal_identification import identify_modal

    r0 = recordings[0]
    kind = next((k for k in ("y", "a", "v") if set(r0.inputs) <= set(getattr(r0, _RESPONSE[k][1]))), None)
    if kind is None:
        raise ValueError(f"without a model, every input DOF must also be measured (y:, v: or a:) to "
                         f"mass-normalise the identified modes; inputs {sorted(r0.inputs)} lack a response channel")
    response, attr = _RESPONSE[kind]

    def centred(r):
        chans = {d: x - x.mean() for d, x in getattr(r, attr).items()}
        # attr names one of outputs/velocities/accelerations; pyright checks a ** dict against every keyword
        return rom.Recording(r.t, {d: x - x.mean() for d, x in r.inputs.items()},
                             **{attr: chans})  # pyright: ignore[reportArgumentType]

    nper = int(min(4096, max(256, 2 ** int(np.log2(r0.t.size / 4)))))
    est = estimate_frf([centred(r) for r in recordings], response=response, nperseg=nper)
    frf = est.h1
    fmin, fmax = float(frf.freq[1]), min(0.6 * 0.5 / r0.dt, float(frf.freq[-1]))
    n_lines = int(np.sum((frf.freq >= fmin) & (frf.freq <= fmax)))
    res = identify_modal(frf, fmin=fmin, fmax=fmax, n_modes=n_modes, order_max=int(min(30, max(4, n_lines // 4))))
    if not res.mass_normalised:
        raise ValueError("the identified modes could not be mass-normalised (a driving-point FRF is needed)")
    m = res.model
    progress(f"  baseline identified from the recordings ({response} FRF): {m.n_modes} modes at "
             f"{np.round(np.asarray(m.frequencies_hz), 3).tolist()} Hz")
    return rom.ModalROM(m.omega, np.clip(np.asarray(m.zeta), 1e-4, 0.5), m.phi, list(m.dofs),
                        meta={"source": f"identified from the recordings (H1 {response} FRF + identify_modal)"})


def _output_matrix(model, recordings):
    """Channels [(kind, dof)], their index into [y | v | a] of the model DOFs, and (T, n_out) per record."""
    chans = channels_of(recordings[0], model)
    n = model.n_dofs
    sel = np.array([KIND_INDEX[k] * n + model.dof_index(d) for k, d in chans])
    groups = {"y": "outputs", "v": "velocities", "a": "accelerations"}
    ys = [np.column_stack([getattr(r, groups[k])[d] for k, d in chans]) for r in recordings]
    return chans, sel, ys


KIND_INDEX = {"y": 0, "v": 1, "a": 2}
SCREEN_LANES = 32  # screening lanes per device and call (one vmapped LM each; a wide batch amortises the loop)
N_CARRIED = 2  # best unaccepted joint fits of a round refitted again in the next (see _carried_lanes)


# ------------------------------------------------------------------ driver
def diagnose(
    recordings,
    validation=None,
    model: rom.ModalROM | None = None,
    *,
    laws=cand.FITTED_LAWS,
    dofs=None,
    thresholds: Thresholds | None = None,
    refit_linear: bool | None = None,
    max_terms: int = 3,
    screen_steps: int = 12,
    refine_steps: int = 30,
    n_refine: int | None = None,
    screen_samples: int = 6000,
    polish_steps: int = 8,
    substeps: int = 1,
    progress=print,
    synthetic: bool = False,
    sensors: dict | None = None,
) -> Diagnosis:
    """Diagnose what a ROM lacks against recordings (see module docstring).

    Args:
        recordings: training ``rom.Recording`` objects or CSV paths (free-run; any
            mix of y:, v:, a: channels, compared in the measured quantity).
        validation: held-out recordings for the verdict; if none are
            given and there are several training recordings, the last one is held out.
        model: the ROM to diagnose (``rom.ModalROM``; its ``gamma`` is kept); if
            None a linear baseline is identified from the recordings.
        laws: candidate law names (default: the whole library).
        dofs: candidate DOFs (default: every model DOF).
        refit_linear: refit omega, zeta and the input scale together with the laws
            (default: only for an identified baseline).  Output and input offsets and
            each training record's initial state are always refitted in the joint fits.
        max_terms: most laws added (one per round, every chosen term refitted jointly).
        progress: a callable for progress lines, or None.
        screen_samples: training records longer in all than twice this are
            screened on this many samples (4 segments spread evenly over the records,
            so every amplitude level of a stepped test is seen, see
            ``segment_problem``); the best (law, DOF) pairs are then fitted jointly
            on the full records (``polish_steps`` LM steps), from which every
            reported number comes.  The screening's cost is proportional to it (all
            laws x DOFs x starts, 100+ lanes for the whole library): 6000 keeps a
            60 000-sample record's screening to a tenth of its samples; raise it where
            the effect shows in only a short part of a long record.
        sensors: output points that are not model DOFs: name -> mode-shape row (one
            value per mode of ``model``; same normalisation as ``model.phi``).  Default:
            the model file's ``sensors`` block (``rom._io.sensor_rows``), if any.
            Recordings may then carry y:/v:/a: channels there; laws act at model DOFs.
    """
    say = progress or (lambda *_: None)
    th = thresholds or Thresholds()
    t_all = time.perf_counter()
    timings = {}
    recordings = _as_recordings(recordings, "recordings")
    validation = _as_recordings(validation, "validation")
    if model is not None and not isinstance(model, rom.ModalROM):
        if isinstance(model, rom.AugmentedROM):
            raise TypeError("model: pass the plain rom.ModalROM; extra forces already in it are not diagnosed")
        raise TypeError(f"model must be a rom.ModalROM or None, got {type(model).__name__}")
    if not recordings:
        raise ValueError("recordings: at least one recording is needed")
    if not isinstance(max_terms, int) or max_terms < 1:
        raise ValueError(f"max_terms must be a positive integer, got {max_terms!r}")
    if not validation and len(recordings) > 1:
        validation = [recordings[-1]]
        recordings = recordings[:-1]
    baseline_source = "given model"
    if model is None and sensors:
        raise ValueError("sensors: mode-shape rows belong to a given model's modes; pass model= (without a model "
                         "every measured point is a DOF of the identified baseline)")
    sensor_rows = {}
    if model is not None:
        from rom._io import check_sensor_rows
        from rom._io import sensor_rows as _file_sensors

        sensor_rows = (check_sensor_rows({k: np.asarray(v, float) for k, v in dict(sensors).items()}, model, "sensors")
                       if sensors else _file_sensors(model))
    if sensor_rows:
        model = with_sensors(model, sensor_rows)
    if model is None:
        check_recordings(None, recordings + validation)
        t0 = time.perf_counter()
        model = identify_baseline(recordings, progress=say)
        baseline_source = "linear baseline identified from the recordings"
        timings["baseline_identification"] = round(time.perf_counter() - t0, 2)
        refit_linear = True if refit_linear is None else refit_linear
    refit_linear = bool(refit_linear)
    dt = check_recordings(model, recordings, "recordings", min_cycles=th.min_cycles, sensors=tuple(sensor_rows))
    if validation:
        check_recordings(model, validation, "validation", min_cycles=th.min_cycles, sensors=tuple(sensor_rows))
        if abs(validation[0].dt - dt) > 1e-9 * dt or _channel_set(validation[0]) != _channel_set(recordings[0]):
            raise ValueError("validation recordings must have the sample step and output channels of the training ones")
    if isinstance(laws, str):
        laws = (laws,)
    for laws_name in laws:
        rom.get_law(laws_name)
        if laws_name != "none" and laws_name not in cand.FITTED_LAWS:
            raise ValueError(f"laws: {laws_name!r} has no fitted form; choose from {cand.FITTED_LAWS}")
    laws = tuple(law_ for law_ in laws if law_ != "none")  # 'none' is the baseline itself
    dofs = [d for d in model.dofs if d not in sensor_rows] if dofs is None else list(dofs)
    for d in dofs:
        model.dof_index(d)
        if d in sensor_rows:
            raise ValueError(f"dofs: {d!r} is a sensor point, not a model DOF; laws act at model DOFs")

    chans, sel, y_train = _output_matrix(model, recordings)
    _, _, y_val = _output_matrix(model, validation) if validation else (None, None, [])
    outs = [f"{k}:{d}" for k, d in chans]
    f_train = [jnp.asarray(r.force_matrix(model.dofs)) for r in recordings]
    f_val = [jnp.asarray(r.force_matrix(model.dofs)) for r in validation]
    loads_train = [model.modal_load(f) for f in f_train]
    loads_val = [model.modal_load(f) for f in f_val]
    in_dofs = sorted(recordings[0].inputs, key=model.dof_index)
    in_idx = np.array([model.dof_index(d) for d in in_dofs])

    # -- noise floor (per channel) ----------------------------------------------
    sig2 = np.mean([views.noise_std(y, dt) ** 2 for y in y_train], axis=0)
    sigma = np.sqrt(np.maximum(sig2, 1e-30))
    n_train = int(sum(y.size for y in y_train))

    # -- baseline free run ------------------------------------------------------
    from ._augmented import simulate_augmented

    base_resp = [simulate_augmented(model, f, dt, throw=False) for f in f_train]
    v_phys = [np.asarray(r.v @ model.phi.T) for r in base_resp]
    q_rms = np.std(np.concatenate([np.asarray(r.q) for r in base_resp]), axis=0) + 1e-30
    init_scale = np.concatenate([q_rms, q_rms * np.asarray(model.omega)])
    in_scale = np.array([float(np.std(np.concatenate([np.asarray(f)[:, i] for f in f_train]))) or 1.0
                         for i in in_idx])
    problem = cand.FitProblem(model, dt, loads_train, y_train, loads_val, y_val, sel, sigma,
                              cand.dof_scales(model, [np.asarray(r.y) for r in base_resp], v_phys), refit_linear,
                              substeps, None, in_idx, in_scale, init_scale, n_slots=max_terms)
    floor = float(np.sqrt(np.sum(sig2 * np.sum([np.asarray(y).shape[0] for y in y_train])
                                 * problem.channel_weights(y_train))))
    say(f"  noise floor: NRMSE {floor:.4g} (per-channel sigma {np.array2string(sigma, precision=3)})")
    L = problem.layout()
    free_joint = L.free(range(L.K), lin=refit_linear, scale=refit_linear, offsets=True, init=True)
    n_refine = 6 if n_refine is None else max(2, int(n_refine))  # the control lane + candidates
    # the baseline and every joint fit share one compiled fit (all slots free), wide enough for a round's
    # joint fits (the control, the n_refine - 1 screened pairs, the carried ones) in ONE call.  On the whole
    # record a pass costs in proportion to the lanes per device, padding lanes included (60 000 samples,
    # 2 cores, 20 free parameters, 2026-12-25: 8 lanes 3.3 s, 2 lanes 0.86 s), so a call of few lanes (the
    # baseline, the parsimony and backward refits) pays for the width; a second, narrow compiled fit for
    # those saved 9.5 s of a warm 121 s diagnosis but cost 27 s of compiling in a cold one, so there is one
    # (a device whose lanes are all padding still stops after its first pass)
    joint_fitter = cand.BatchFitter(problem, n_lanes=n_refine + N_CARRIED, n_free=free_joint.size)

    t0 = time.perf_counter()
    lane0 = cand.empty_lane(problem)
    th0, m0, ok0, st0 = joint_fitter.fit([lane0], free_joint, refine_steps)
    base_fit = cand.candidate_from_lane(problem, lane0, th0[0], m0[0], ok0[0], st0[0], free_joint,
                                        time.perf_counter() - t0)
    timings["baseline_fit_and_compile"] = round(time.perf_counter() - t0, 2)
    model_b = base_fit.base_model(model, fold_scale=abs(base_fit.input_scale - 1) > 1e-12)
    base_resp = [simulate_augmented(model_b, f, dt, throw=False) for f in f_train]
    y_sim = [channel_outputs_of(model_b, sel, r) for r in base_resp]
    res0_full = cand.simulate_problem(problem, base_fit.theta, lane0)
    res0 = res0_full[: y_train[0].shape[0]] * sigma  # first record, in measured units (offsets included)
    # long records: screen on segments, fit jointly on the full records
    screen_problem = cand.segment_problem(problem, [np.asarray(r.q) for r in base_resp],
                                          [np.asarray(r.v) for r in base_resp], y_sim, budget=screen_samples)
    if screen_problem is None:
        screen_problem = problem
        joint_steps = refine_steps
    else:
        joint_steps = polish_steps
        say(f"  screening on {len(screen_problem.y_train)} segments, {screen_problem.n_train_samples} of "
            f"{problem.n_train_samples} samples; the best pairs are fitted jointly on the full records")
    # screening frees only the new term (and the linear parameters): its own, cheaper compiled fit
    # every round screens all its lanes (law x DOF x start) in calls of SCREEN_LANES per device: a size that
    # does not depend on the laws, so one compiled screening fit serves every law set of a problem's shapes
    def screening_fitter(sp):  # same shapes for every round's segments: one compiled fit
        return cand.BatchFitter(sp, n_lanes=SCREEN_LANES * len(jax.local_devices()),
                                n_free=sp.layout().free([0], lin=refit_linear).size)

    screen_fitter = screening_fitter(screen_problem)
    n_screen = screen_problem.n_train
    excess = base_fit.chi2_train / n_train
    say(f"  baseline: NRMSE train {base_fit.nrmse_train:.4g}, validation {base_fit.nrmse_validation:.4g}; "
        f"misfit {excess:.3g} x noise variance")

    # -- localisation views -------------------------------------------------------
    t0 = time.perf_counter()
    wins, wc, wr = views.residual_windows(res0, sigma, dt)
    f_sp, p_sp, p_floor = views.residual_spectrum(res0, sigma, dt)
    bands = views.merge_intervals(p_sp > 10 * p_floor, f_sp)
    u0 = np.asarray(f_train[0])[:, in_idx]
    try:
        frf_mm = views.frf_mismatch(u0, y_train[0], y_train[0] - res0, dt)
    except Exception:  # no resolvable peaks: the view is left out, never the diagnosis
        frf_mm = {"peaks_sim_hz": [], "peaks_rec_hz": [], "shift_hz": []}
    rf, rf_explained, sindy = {}, {}, []
    y_chans = [d for k, d in chans if k == "y"]
    if len(y_chans) >= model.n_modes and len(y_chans) == model.n_dofs:
        try:
            y_disp = np.column_stack([recordings[0].outputs[d] for d in model.dofs])
            rf = views.restoring_force(model_b, y_disp, np.asarray(f_train[0]), dt)
            rf_explained = {d: rf[d]["explained"] for d in rf}
        except Exception:
            rf = {}
    timings["views"] = round(time.perf_counter() - t0, 2)

    # -- rounds: add one law at a time, every chosen term refitted jointly ----------------
    t_c = time.perf_counter()
    current = base_fit
    chosen, rounds = [], []
    round1, previous = [], []
    has_val = bool(y_val)
    n_val = int(sum(y.size for y in y_val)) if has_val else 0
    for round_i in range(2 * max_terms):
        now = current.chi2_train / n_train
        free_slots = [k for k in range(L.K) if current.lane["laws"][k] == "none"]
        if now <= th.excess or not laws or not free_slots:
            break
        slot = free_slots[0]
        assert current.lane is not None  # every fit of this loop comes from candidate_from_lane
        if round_i > 0 and screen_problem is not problem:
            # later rounds screen from the model so far: its segments start from ITS states (those of the
            # linear baseline would leave every law the misfit the chosen terms already removed)
            states = cand.lane_states(problem, current.theta, current.lane)
            screen_problem = cand.segment_problem(problem, *([s[i] for s in states] for i in range(3)),
                                                  budget=screen_samples)
            assert screen_problem is not None  # the records and the budget are those of the first round
            screen_fitter = screening_fitter(screen_problem)
        base_lane = cand.transfer(current.lane, problem, screen_problem)
        free_screen = screen_problem.layout().free([slot], lin=refit_linear)
        screened = []
        # every law's lanes (law x DOF x start) in one batched call: the vmapped LM's cost per step hardly
        # grows with the lane count, so one wide batch is several times faster than one call per law
        t0 = time.perf_counter()
        per_law = _screening_lanes(screen_problem, laws, dofs, base_lane, slot)
        all_lanes = [ln for _, lanes in per_law for ln in lanes]
        if not all_lanes:  # every (law, DOF) pair is in the model already
            break
        # a round of few lanes on the whole record (one law, short records) runs through the joint fits'
        # compiled program (its free-index padding is a dummy entry): two of its calls cost less than
        # compiling the wide screening fit, some 20-40 s
        fitter = (joint_fitter if screen_problem is problem and len(all_lanes) <= 2 * joint_fitter.n_lanes
                  else screen_fitter)
        th_all, m_all, _, _ = fitter.fit(all_lanes, free_screen, screen_steps)
        t_screen = time.perf_counter() - t0
        at = 0
        for law, lanes in per_law:
            th_, m_ = th_all[at:at + len(lanes)], m_all[at:at + len(lanes)]
            at += len(lanes)
            best_at = {}  # DOF -> (misfit, lane index)
            for i, ln in enumerate(lanes):
                c2 = m_[i, 0] if np.isfinite(m_[i, 0]) else np.inf
                if ln["dofs"][slot] not in best_at or c2 < best_at[ln["dofs"][slot]][0]:
                    best_at[ln["dofs"][slot]] = (c2, i)
            for d, (c2, i) in best_at.items():
                screened.append((c2, dict(lanes[i], theta=th_[i])))
            if best_at:
                bd = min(best_at, key=lambda d: best_at[d][0])
                say(f"  round {round_i + 1}: {law:<20s} screened at {len(dofs)} DOFs: best {bd} misfit "
                    f"{best_at[bd][0] / n_screen:.4g} x noise")
        say(f"  round {round_i + 1}: {len(all_lanes)} screening lanes ({len(laws)} laws x {len(dofs)} DOFs x "
            f"starts) in {t_screen:.1f} s")
        timings["screening"] = round(timings.get("screening", 0.0) + t_screen, 2)
        screened.sort(key=lambda t: t[0])
        t0 = time.perf_counter()
        # the model so far, refitted by as many more steps, is the control every candidate must beat (else
        # the extra steps of a joint fit would pass for evidence of one more law)
        lanes = [current.lane] + [cand.transfer(ln, screen_problem, problem, fill=current.theta)
                                  for _, ln in screened[:n_refine - 1]]
        lanes += _carried_lanes(problem, previous, lanes, slot, N_CARRIED)
        fits = _joint(problem, joint_fitter, lanes, free_joint, joint_steps)
        control, fits = fits[0], fits[1:]
        if control.chi2_train < current.chi2_train:
            control.reduced_from = current.reduced_from
            if chosen:
                chosen[-1] = control
            current = control
        now = current.chi2_train / n_train
        if now <= th.excess:
            break
        fits = _apply_parsimony(problem, joint_fitter, fits, free_joint, joint_steps, slot)
        fits.sort(key=lambda c: (c.bic, c.chi2_validation if has_val else 0.0))
        say(f"  round {round_i + 1}: {len(lanes) - 1} (law, DOF) pairs fitted jointly with "
            f"{len(chosen)} chosen term(s) ({time.perf_counter() - t0:.1f} s)")
        if round_i == 0:
            round1 = fits
        accepted = None
        for c in fits:
            if _significant(c, current, th, has_val, n_val, n_train):
                accepted = c
                break
        rounds.append({"round": round_i + 1, "accepted": None if accepted is None else
                       {"name": accepted.name, "dof": accepted.dof},
                       "misfit_before_over_noise": float(now),
                       "alternatives": [dict(c.to_dict(), bic_minus_current=c.bic - current.bic)
                                        for c in fits if c is not accepted]})
        if accepted is None:
            break
        previous = [c for c in fits if c is not accepted]
        say(f"  round {round_i + 1}: + {accepted.name} at {accepted.dof} "
            f"({', '.join(f'{k}={v:.4g}' for k, v in accepted.parameters.items())}); BIC "
            f"{accepted.bic - current.bic:+.4g}, validation NRMSE {current.nrmse_validation:.4g} -> "
            f"{accepted.nrmse_validation:.4g}")
        chosen.append(accepted)
        current = accepted
        if len(chosen) > 1:  # stepwise: a law the later ones make redundant is dropped (BIC lower without it)
            current, dropped = _backward(problem, joint_fitter, current, chosen, free_joint, joint_steps)
            if dropped is not None:
                say(f"  round {round_i + 1}: - {dropped.name} at {dropped.dof} (redundant with the laws added "
                    f"after it: BIC lower without it)")
                rounds[-1]["dropped"] = {"name": dropped.name, "dof": dropped.dof}
                chosen = [c for c in chosen if c is not dropped]
    timings["candidates"] = round(time.perf_counter() - t_c, 2)
    timings["joint_fits"] = round(timings["candidates"] - timings.get("screening", 0.0), 2)  # whole-record fits

    best = chosen[0] if chosen else None
    final = current
    augmented = final.augmented(model) if chosen else rom.AugmentedROM(model_b)
    aug_fit = final
    significant_mismatch = excess > th.excess

    # -- honest limits: is what is left noise? where is the rest? -----------------------
    ron = final.residual_over_noise_validation if has_val else final.residual_over_noise_train
    explained = bool(ron**2 <= th.explained_excess)
    res_f = cand.simulate_problem(problem, final.theta, final.lane)[: y_train[0].shape[0]] * sigma
    unexplained = _unexplained(res_f, sigma, dt, chans, y_train[0], ron, final, floor, th)
    view_data_unexplained = None
    if not explained:
        view_data_unexplained = _residual_surface(augmented, recordings[0], res_f, sigma, chans, unexplained, dt)

    # -- mismatch summary ------------------------------------------------------------------
    loc_dof = best.dof if best else None
    amp_range = None
    if loc_dof is not None:
        yd = np.asarray(base_resp[0].y)[:, model.dof_index(loc_dof)]
        amp_range, _, _ = views.amplitude_profile(yd, res0, sigma)
    names = ", ".join(f"{c.name} at {c.dof}" for c in chosen)
    tail = ("the repaired model's residual is consistent with the noise" if explained else
            f"the repaired model's residual is still {ron:.3g} x the noise floor: the mismatch is only partly "
            f"explained (see 'Unexplained')")
    if not significant_mismatch:
        summary = (f"Baseline misfit is {excess:.3g} x the noise variance (threshold {th.excess:g}): "
                   f"nothing significant is missing.")
    elif best is None:
        summary = (f"Baseline misfit is {excess:.3g} x the noise variance, but no candidate law improves the "
                   f"held-out fit significantly: the mismatch is not one of the library's effects; {tail}.")
    else:
        shift = ", ".join(f"{s:+.3g}" for s in frf_mm.get("shift_hz", []))
        summary = (f"Baseline misfit {excess:.3g} x noise variance; residual largest in "
                   f"{len(wins)} time window(s) and {len(bands)} band(s); FRF resonance shifts (Hz): "
                   f"[{shift}]. Explanation ({len(chosen)} law(s), chosen by BIC): {names}; {tail}.")
    mismatch = {"significant": bool(significant_mismatch and best is not None), "dof": loc_dof,
                "dofs": [c.dof for c in chosen],
                "windows_s": wins if significant_mismatch else [], "bands_hz": bands if significant_mismatch else [],
                "amplitude_range": amp_range, "summary": summary,
                "misfit_over_noise": float(excess), "frf_peaks_sim_hz": frf_mm.get("peaks_sim_hz", []),
                "frf_peaks_rec_hz": frf_mm.get("peaks_rec_hz", []),
                "restoring_force_explained": rf_explained}
    if rf and loc_dof in rf:
        sindy = views.sindy_proposal(rf[loc_dof])
    elif rf:
        top = max(rf_explained, key=lambda d: rf_explained[d])
        sindy = views.sindy_proposal(rf[top])
    timings["total"] = round(time.perf_counter() - t_all, 2)
    say(f"  verdict: {names or 'none'} (validation NRMSE {base_fit.nrmse_validation:.4g} -> "
        f"{aug_fit.nrmse_validation:.4g}); residual {ron:.3g} x noise, explained: {explained}; "
        f"{timings['total']:.1f} s")
    view_data = {"residual": res0, "t": recordings[0].t, "outputs": outs, "window_centres": wc,
                 "window_ratio": wr, "spectrum": (f_sp, p_sp, p_floor), "frf": frf_mm, "restoring_force": rf,
                 "restoring_force_explained": rf_explained, "sindy": sindy, "y_rec": y_train[0],
                 "y_base": y_train[0] - res0, "residual_final": res_f, "unexplained_surface": view_data_unexplained}
    # before/after overlay on the first validation (else training) recording
    show = validation[0] if validation else recordings[0]
    f_show = jnp.asarray(show.force_matrix(model.dofs))
    off_b = np.asarray(base_fit.output_offsets)
    off_a = np.asarray(final.output_offsets)
    view_data["overlay"] = {
        "t": show.t, "y_rec": (y_val[0] if validation else y_train[0]),
        "y_before": channel_outputs_of(model_b, sel, simulate_augmented(model_b, f_show, dt, throw=False)) + off_b,
        "y_after": channel_outputs_of(augmented.model, sel, simulate_augmented(augmented, f_show, dt, throw=False))
        + off_a, "label": "validation" if validation else "training"}
    alternatives = [a for r in rounds for a in r["alternatives"]]
    if sensor_rows:  # the returned models keep the model's DOFs; the (refitted) sensor rows go to 'sensors'
        model_b = _without_sensors(model_b, list(sensor_rows))
        augmented = rom.AugmentedROM(_without_sensors(augmented.model, list(sensor_rows)), augmented.extra_forces)
    return Diagnosis(baseline=model_b, baseline_source=baseline_source,
                     noise_sigma={d: float(s) for d, s in zip(outs, sigma)}, noise_floor=floor,
                     baseline_fit=base_fit, mismatch=mismatch, candidates=round1, missing_physics=chosen,
                     augmented=augmented, augmented_fit=aug_fit, views=view_data, timings=timings,
                     recordings=recordings, validation=validation, synthetic=synthetic, explained=explained,
                     residual_over_noise=float(ron), unexplained=unexplained, rounds=rounds,
                     alternatives=alternatives, channels=outs, sensors=list(sensor_rows))


def with_sensors(model, rows: dict):
    """The model with one output row per sensor appended (name -> mode-shape row): its outputs there are row @ q."""
    return rom.ModalROM(model.omega, model.zeta, np.vstack([np.asarray(model.phi)] + [np.asarray(r)[None] for r in
                                                                                    rows.values()]),
                        list(model.dofs) + list(rows), model.quadratic, model.cubic, model.meta)


def _without_sensors(model, names):
    """The model without its trailing sensor rows, which are kept in its ``sensors`` block (meta extra_fields)."""
    from rom._io import SENSORS_FIELD

    n = model.n_dofs - len(names)
    phi = np.asarray(model.phi)
    meta = dict(model.meta)
    extra = dict(meta.get("extra_fields") or {})
    extra[SENSORS_FIELD] = {k: phi[n + i].tolist() for i, k in enumerate(names)}
    meta["extra_fields"] = extra
    return rom.ModalROM(model.omega, model.zeta, phi[:n], list(model.dofs)[:n], model.quadratic, model.cubic, meta)


def channel_outputs_of(model, sel, resp):
    return cand.channel_outputs(model, sel, resp.q, resp.v, resp.a)


def _joint(problem, fitter, lanes, free_idx, steps):
    if not lanes:
        return []
    t0 = time.perf_counter()
    th_, m_, ok_, st_ = fitter.fit(lanes, free_idx, steps)
    secs = (time.perf_counter() - t0) / len(lanes)
    return [cand.candidate_from_lane(problem, ln, th_[i], m_[i], ok_[i], st_[i], free_idx, secs)
            for i, ln in enumerate(lanes)]


def _backward(problem, fitter, current, chosen, free_idx, steps):
    """(model, dropped law or None): every earlier law removed in turn and the rest refitted jointly."""
    lanes, which = [], []
    for c in chosen[:-1]:
        slot = next(k for k in range(len(current.lane["laws"]))
                    if (current.lane["laws"][k], current.lane["dofs"][k]) == (c.name, c.dof))
        lanes.append(cand.with_term(problem, current.lane, slot, "none", None))
        which.append(c)
    fits = _joint(problem, fitter, lanes, free_idx, steps)
    i = int(np.argmin([f.bic for f in fits]))
    if fits[i].bic >= current.bic:
        return current, None
    best = fits[i]  # its newest law is the current one (the lane keeps its 'newest' slot)
    best.reduced_from = current.reduced_from
    chosen[-1] = best
    return best, which[i]


def _held_pairs(lane, but=None) -> set:
    """The (law, DOF) pairs a lane holds (every slot but ``but``)."""
    return {(law, d) for k, (law, d) in enumerate(zip(lane["laws"], lane["dofs"])) if law != "none" and k != but}


def _screening_lanes(problem, laws, dofs, base_lane, slot):
    """[(law, its lanes: DOF x start, the law in ``slot`` of ``base_lane``)] for every (law, DOF) pair the model
    does not hold yet: a round adds a law; one already chosen is refined by the joint refits, never added twice."""
    held = _held_pairs(base_lane)
    out = []
    for law in laws:
        new_dofs = [d for d in dofs if (law, d) not in held]
        if new_dofs:
            out.append((law, [dict(ln, newest=slot) for ln in cand.lanes_for(problem, law, new_dofs, base_lane, slot)]))
    return out


def _carried_lanes(problem, previous, lanes, slot, n):
    """Lanes for the ``n`` best of the previous round's unaccepted joint fits (ranked by BIC) in ``slot`` of the
    model so far (``lanes[0]``), from their fitted values; pairs already in ``lanes`` or in the model are skipped.

    A round screens with the chosen terms held fixed: a law whose effect the newest term partly absorbed then
    screens no better than the model so far and would not be refitted, though jointly (every term free) it
    ranked high a round before."""
    base = lanes[0]
    have = _held_pairs(base) | {(ln["laws"][slot], ln["dofs"][slot]) for ln in lanes[1:]}
    out = []
    for c in previous:
        if len(out) == n:
            break
        if c.name == "none" or (c.name, c.dof) in have:
            continue
        k = c.lane["newest"]
        lane = cand.with_term(problem, base, slot, c.name, c.dof, np.asarray(c.theta)[k * cand.P_MAX:(k + 1) * cand.P_MAX])
        lane["newest"] = slot
        out.append(lane)
        have.add((c.name, c.dof))
    return out


def _parsimony_lanes(problem, fits, slot):
    """(fits kept as they are, lanes of the simpler laws, the law each replaces) for the parsimony rule.

    A fit whose newest law reduces to nothing (a gap wider than the response) or to a (law, DOF) pair the
    model holds already adds no law: it is dropped (the model so far is the round's control)."""
    keep, reduced_lanes, origin = [], [], []
    for c in fits:
        red = cand.reduced_law(c.name, c.parameters, problem.dof_scales[c.dof]) if c.dof else None
        if red is None:
            keep.append(c)
            continue
        law, params = red
        if law == "none" or (law, c.dof) in _held_pairs(c.lane, but=slot):
            continue
        lane = cand.with_term(problem, c.lane, slot, law, c.dof, cand.theta_for(law, params, problem.dof_scales[c.dof]))
        lane["newest"] = slot
        reduced_lanes.append(lane)
        origin.append(c.name)
    return keep, reduced_lanes, origin


def _apply_parsimony(problem, fitter, fits, free_idx, steps, slot):
    """Replace every fit whose newest law reduces to a simpler one at its parameters by the simpler law's fit."""
    keep, reduced_lanes, origin = _parsimony_lanes(problem, fits, slot)
    for c, src in zip(_joint(problem, fitter, reduced_lanes, free_idx, steps), origin):
        c.reduced_from = src
        if all((k.name, k.dof) != (c.name, c.dof) or k.bic > c.bic for k in keep):
            keep = [k for k in keep if (k.name, k.dof) != (c.name, c.dof)] + [c]
    return keep


def _significant(c, current, th, has_val, n_val, n_train) -> bool:
    """The rule for adding a law: BIC prefers it and it removes a clear share of the held-out misfit."""
    if c.name == "none":
        return False
    if current.bic - c.bic <= th.min_delta_bic:
        return False
    if has_val:
        gain = 1 - c.nrmse_validation / current.nrmse_validation
        drop = (current.chi2_validation - c.chi2_validation) / n_val
        return bool(gain > th.min_gain and drop > th.min_chi2_drop)
    return bool(1 - c.nrmse_train / current.nrmse_train > th.min_gain)


def _unexplained(res, sigma, dt, chans, y_rec, ron, final, floor, th) -> dict:
    """Where and how large the part of the residual above the noise is (first training record)."""
    ratio = np.sqrt(np.mean((res / sigma) ** 2, axis=0))
    worst = int(np.argmax(ratio))
    wins, _, _ = views.residual_windows(res, sigma, dt)
    f, p, p_floor = views.residual_spectrum(res, sigma, dt)
    bands = views.merge_intervals(p > 4 * p_floor, f)
    model_out = (y_rec - res)[:, worst]
    amp, edges, prof = views.amplitude_profile(model_out, res[:, [worst]], sigma[[worst]])
    kind, dof = chans[worst]
    nrmse_now = final.nrmse_validation if np.isfinite(final.nrmse_validation) else final.nrmse_train
    excess_nrmse = float(np.sqrt(max(nrmse_now**2 - floor**2, 0.0)))
    return {"residual_over_noise_per_channel": {f"{k}:{d}": float(r) for (k, d), r in zip(chans, ratio)},
            "worst_channel": f"{kind}:{dof}", "dof": dof, "windows_s": wins, "bands_hz": bands,
            "amplitude_range": amp, "amplitude_quantity": kind,
            "nrmse_above_noise": excess_nrmse,
            "share_of_residual_above_noise": float(max(0.0, 1 - 1 / max(ron, 1e-12) ** 2)),
            "threshold_over_noise": float(np.sqrt(th.explained_excess))}


def _residual_surface(augmented, rec, res, sigma, chans, unexplained, dt, n_bins: int = 16):
    """Nonparametric view of the unexplained part: residual binned over (y, v) of the repaired model at its DOF."""
    from ._augmented import simulate_augmented

    model = augmented.model
    dof = unexplained["dof"]
    c = [f"{k}:{d}" for k, d in chans].index(unexplained["worst_channel"])
    r = simulate_augmented(augmented, rec.force_matrix(model.dofs), dt, throw=False)
    i = model.dof_index(dof)
    y = np.asarray(r.y)[:, i]
    v = np.asarray(r.v @ model.phi.T)[:, i]
    ye = np.quantile(y, np.linspace(0.005, 0.995, n_bins + 1))
    ve = np.quantile(v, np.linspace(0.005, 0.995, n_bins + 1))
    s, _, _ = np.histogram2d(y, v, [ye, ve], weights=res[:, c])
    n, _, _ = np.histogram2d(y, v, [ye, ve])
    grid = np.where(n >= 3, s / np.maximum(n, 1), np.nan)
    return {"dof": dof, "channel": unexplained["worst_channel"], "y": y, "v": v, "residual": res[:, c],
            "y_edges": ye, "v_edges": ve, "mean_residual": grid, "sigma": float(sigma[c])}
