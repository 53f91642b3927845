"""Host-device set-up that must happen before JAX is imported.

On a CPU, one XLA device runs a batched scan on about one core.  Splitting the
batch over several *host* devices (``--xla_force_host_platform_device_count``)
uses every core.  XLA reads that flag once, when JAX initialises its backend, so
it has to be in ``XLA_FLAGS`` before ``import jax``.  Importing ``integrators``
(or ``rom``/``identification``, which import it) does this for you when JAX has
not been imported yet:

* ``ROM_HOST_DEVICES=N`` asks for N host devices (``0`` or ``1`` disables it);
* unset, N = the number of CPU cores (at most 8);
* an ``XLA_FLAGS`` that already names the flag is left untouched.

If JAX was imported first, nothing is changed and batched runs use whatever
devices JAX already has (see :func:`integrators.host_device_count_hint`).
"""

from __future__ import annotations

import os
import sys

_FLAG = "--xla_force_host_platform_device_count"


def _requested_count() -> int:
    raw = os.environ.get("ROM_HOST_DEVICES")
    if raw is None:
        return max(1, min(8, os.cpu_count() or 1))
    try:
        return max(1, int(raw))
    except ValueError:
        raise ValueError(
            f"ROM_HOST_DEVICES must be an integer number of host devices, got {raw!r}"
        ) from None


def configure_host_devices() -> bool:
    """Add the host-device flag to ``XLA_FLAGS`` if JAX is not imported yet.

    Returns True when the flag was set by this call.
    """
    if "jax" in sys.modules:
        return False
    flags = os.environ.get("XLA_FLAGS", "")
    if _FLAG in flags:
        return False
    n = _requested_count()
    if n <= 1:
        return False
    os.environ["XLA_FLAGS"] = (flags + f" {_FLAG}={n}").strip()
    return True


def host_device_count_hint() -> str:
    """A one-line explanation for users whose batch runs on a single device."""
    return (
        f"set XLA_FLAGS={_FLAG}=<cores> (or ROM_HOST_DEVICES=<cores>) before "
        "importing jax to spread batched runs over all CPU cores"
    )
