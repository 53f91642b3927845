"""Process-wide JAX settings, chosen by the application, never by an import.

Importing ``integrators``, ``rom`` or ``identification`` changes neither
``os.environ`` nor the JAX configuration.  The application (the command line,
a benchmark, the test configuration, a notebook's first cell) calls
:func:`configure` once, right after its imports and before the first JAX
computation::

    import rom
    rom.configure()            # float64, one CPU device per core (at most 8)

Where float64 is expected but not enabled (a ``ModalROM`` built with the
default dtype, an :func:`integrators.integrate` call given float64 NumPy data),
the library warns once with :class:`Float64DisabledWarning` naming that call;
an explicit float32 run (``dtype=jnp.float32``, float32 JAX arrays) does not
warn.
"""

from __future__ import annotations

import os
import sys
import warnings
from pathlib import Path
from typing import Literal

import jax
import numpy as np

_FLAG = "--xla_force_host_platform_device_count"
MAX_AUTO_CPU_DEVICES = 8
FIX = "call rom.configure() (or integrators.configure()) right after the imports"


class Float64DisabledWarning(UserWarning):
    """float64 data meets a JAX without ``jax_enable_x64``: it is silently rounded to float32."""


class DeviceConfigurationWarning(UserWarning):
    """The CPU device count asked of :func:`configure` can no longer be applied."""


def _auto_cpu_devices() -> int | None:
    """None when XLA_FLAGS names a count (XLA reads it itself), else ROM_HOST_DEVICES, else the cores (at most 8)."""
    if _FLAG in os.environ.get("XLA_FLAGS", ""):
        return None
    raw = os.environ.get("ROM_HOST_DEVICES")
    if raw is None:
        return max(1, min(MAX_AUTO_CPU_DEVICES, os.cpu_count() or 1))
    try:
        return max(1, int(raw))
    except ValueError:
        raise ValueError(f"ROM_HOST_DEVICES must be an integer number of CPU devices, got {raw!r}") from None


def compilation_cache_dir() -> Path:
    """Where :func:`configure` keeps compiled programs: ``ROM_CACHE_DIR``, else ``$XDG_CACHE_HOME/modal-rom/xla``
    (``~/.cache/modal-rom/xla``)."""
    raw = os.environ.get("ROM_CACHE_DIR")
    return Path(raw).expanduser() if raw else user_cache_home() / "xla"


def user_cache_home() -> Path:
    """``$XDG_CACHE_HOME/modal-rom`` (``~/.cache/modal-rom``): the toolkit's caches live below it."""
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return Path(base) / "modal-rom"


def cache_disabled() -> bool:
    """``ROM_NO_CACHE`` is set (and not 0): no cache is read or written, whatever a call asks."""
    return os.environ.get("ROM_NO_CACHE", "").strip() not in ("", "0")


def _use_compilation_cache(cache: bool | str | os.PathLike) -> None:
    if cache is False or cache_disabled():
        jax.config.update("jax_compilation_cache_dir", None)
        return
    if cache is True and getattr(jax.config, "jax_compilation_cache_dir", None):  # (not in the stubs)
        return  # the application (a test configuration, JAX_COMPILATION_CACHE_DIR) chose a folder already
    path = compilation_cache_dir() if cache is True else Path(cache).expanduser()
    try:
        path.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        warnings.warn(f"compilation cache folder {path} cannot be created ({exc.strerror}); compiling without it",
                      stacklevel=3)
        return
    jax.config.update("jax_compilation_cache_dir", str(path))
    # Every program is kept, however quick its compile: JAX's default floor (1 s) skipped half of this
    # toolkit's programs, and the hundreds below 0.2 s still cost a warm `reproduce --quick` about 9 s of
    # compiling, where reading them back takes a fraction of that.
    jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.0)


def configure(*, x64: bool = True, cpu_devices: int | Literal["auto"] | None = "auto",
              compilation_cache: bool | str | os.PathLike | None = None) -> None:
    """Choose float64 and the number of CPU devices for this process (call once, before computing).

    Args:
        x64: ``True`` (the default) switches on ``jax_enable_x64``, the toolkit's
            default precision; ``False`` leaves the setting as it is.  Enabling it
            later is allowed, but arrays made before keep their float32.
        cpu_devices: how many XLA CPU devices batched runs are split over (one
            device runs a batched scan on about one core).  ``"auto"``: the
            count an ``XLA_FLAGS`` ``--xla_force_host_platform_device_count``
            names, else ``ROM_HOST_DEVICES`` if set, else one per core (at
            most 8).  An integer asks for exactly that many; ``None`` leaves
            the device set alone.  It does not change accelerator devices.

        compilation_cache: ``True`` keeps XLA's compiled programs on disk in
            :func:`compilation_cache_dir` (or the folder given), so a second run of
            the same computation skips most of its compilation -- the larger part of
            a short run's wait.  The cache is keyed by the compiled program itself
            (XLA's hash of it, the JAX version and the device), so it is never used
            for a different computation.  ``False`` switches it off, ``None`` (the
            default) leaves JAX's setting as it is, and so does ``True`` where a
            folder is already set (``JAX_COMPILATION_CACHE_DIR``); ``ROM_NO_CACHE=1``
            in the environment switches it off whatever is asked.

    The device count is read by JAX when its backend starts, i.e. at the first
    computation; import order does not matter as long as this call comes first.
    If JAX has already computed something with a different count, the count
    stays and a :class:`DeviceConfigurationWarning` says how to fix it.
    """
    if cpu_devices == "auto":
        n = _auto_cpu_devices()
    elif cpu_devices is None:
        n = None
    elif isinstance(cpu_devices, (int, np.integer)) and not isinstance(cpu_devices, bool) and cpu_devices >= 1:
        n = int(cpu_devices)
    else:
        raise ValueError(f"cpu_devices must be 'auto', None or a positive integer, got {cpu_devices!r}")
    if x64:
        jax.config.update("jax_enable_x64", True)
    if compilation_cache is not None:
        _use_compilation_cache(compilation_cache)
    if n is None:
        return
    try:
        jax.config.update("jax_num_cpu_devices", n)
    except RuntimeError:
        # The backend has started (something ran before this call): the count is fixed for this process.
        have = jax.local_device_count("cpu")
        if have != n:
            warnings.warn(
                f"configure(cpu_devices={n}) came after JAX's first computation, so this process keeps its "
                f"{have} CPU device(s); call rom.configure() right after the imports, before any array is made "
                "(in a notebook: restart the kernel and run that cell first)",
                DeviceConfigurationWarning,
                stacklevel=2,
            )


_warned_x64 = False


def x64_enabled() -> bool:
    """Whether float64 arrays stay float64 now (the global flag or an ``enable_x64`` context); starts no backend."""
    return jax.dtypes.canonicalize_dtype(np.float64) == np.float64


_LIBRARY_DIRS = tuple(
    os.path.dirname(os.path.dirname(os.path.abspath(__file__))) + os.sep + name + os.sep
    for name in ("integrators", "rom", "identification")
)


def _user_stacklevel() -> int:
    """The stacklevel of the first frame outside this toolkit, equinox and JAX (where the user's call is)."""
    frame, level = sys._getframe(1), 1
    while frame is not None:
        name = os.path.abspath(frame.f_code.co_filename)
        if not (name.startswith(_LIBRARY_DIRS) or f"{os.sep}equinox{os.sep}" in name or f"{os.sep}jax{os.sep}" in name):
            return level
        frame, level = frame.f_back, level + 1
    return 1


def warn_if_float64_disabled(what: str) -> bool:
    """Warn once per process that ``what`` expected float64 but JAX runs in float32; True when disabled."""
    global _warned_x64
    if x64_enabled():
        return False
    if not _warned_x64:
        _warned_x64 = True
        warnings.warn(
            f"{what} expects float64 but jax_enable_x64 is off, so it runs in float32: {FIX} "
            "(or pass dtype=jnp.float32 for an explicit float32 run)",
            Float64DisabledWarning,
            stacklevel=_user_stacklevel(),
        )
    return True


def is_host_float64(x) -> bool:
    """True for NumPy/Python data that is float64 on the host (JAX arrays carry their own, chosen dtype)."""
    if x is None or isinstance(x, jax.Array):  # tracers are jax.Arrays too
        return False
    try:
        return np.asarray(x).dtype == np.float64
    except (TypeError, ValueError):
        return False
