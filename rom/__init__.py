"""rom: what the structure is -- modal ROMs, their file formats and simulations.

Importing ``rom`` enables float64 in JAX (``jax_enable_x64``) and, if JAX is
not imported yet, one XLA host device per CPU core (``ROM_HOST_DEVICES=1``
turns that off).  Pass ``dtype=jnp.float32`` to ``ModalROM`` (or call
``model.astype(jnp.float32)``) for an explicit float32 run.
"""

import integrators as _integrators  # noqa: F401  (x64 and host devices first)

from ._data import seed_data
from ._extra_forces import EXTRA_FORCES_FIELD, LAWS, AugmentedROM, ExtraForce, Law, augmented_from_dict, get_law, load_augmented, save_augmented
from ._frf import KINDS as FRF_KINDS, FRFData, load_frf_npz, save_frf_npz
from ._files import atomic_write_bytes, atomic_write_text, save_figure
from ._io import FORMAT, Recording, load_model, model_from_dict, model_to_dict, read_recording, save_model, write_recording
from ._model import ModalROM
from ._polynomial import is_conservative, monomial_indices, n_cubic, n_quadratic, n_quartic, polynomial_potential
from ._simulate import Response, ROMTerm, get_solver, simulate, simulate_many

__all__ = [
    "AugmentedROM",
    "EXTRA_FORCES_FIELD",
    "ExtraForce",
    "LAWS",
    "Law",
    "augmented_from_dict",
    "get_law",
    "load_augmented",
    "save_augmented",
    "FORMAT",
    "FRFData",
    "FRF_KINDS",
    "load_frf_npz",
    "save_frf_npz",
    "ModalROM",
    "Recording",
    "Response",
    "ROMTerm",
    "atomic_write_bytes",
    "seed_data",
    "atomic_write_text",
    "get_solver",
    "is_conservative",
    "load_model",
    "model_from_dict",
    "model_to_dict",
    "monomial_indices",
    "n_cubic",
    "n_quadratic",
    "n_quartic",
    "polynomial_potential",
    "read_recording",
    "save_figure",
    "save_model",
    "simulate",
    "simulate_many",
    "write_recording",
]
