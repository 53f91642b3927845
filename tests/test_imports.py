"""Importing the packages changes nothing; the application chooses precision and devices; imports point one way.

The first two tests run fresh interpreters (this process has been configured by ``conftest.py``), with the
environment variables that could preset JAX removed, so they see exactly what an import does.
"""

from __future__ import annotations

import ast
import os
import subprocess
import sys
import textwrap
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

FRESH_IMPORTS = textwrap.dedent(
    """
    import importlib, os, pkgutil, warnings
    import jax
    env, config = dict(os.environ), dict(jax.config.values)
    for pkg in ("integrators", "rom", "identification"):
        module = importlib.import_module(pkg)
        for info in pkgutil.walk_packages(module.__path__, pkg + "."):
            if not info.name.endswith("__main__"):  # the entry point runs the command line
                importlib.import_module(info.name)
    assert dict(os.environ) == env, {k: os.environ.get(k) for k in set(env) ^ set(os.environ)}
    changed = {k: (config[k], v) for k, v in jax.config.values.items() if config.get(k) != v}
    assert not changed, changed
    assert not jax.config.jax_enable_x64

    import jax.numpy as jnp
    import numpy as np
    import integrators, rom
    # imported first, configured afterwards: no import started JAX's backend, so the count still applies
    rom.configure(x64=False, cpu_devices=3)  # x64=False leaves float32 on, for the warnings below
    assert len(jax.devices("cpu")) == 3, jax.devices("cpu")

    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        explicit = rom.ModalROM([200.0], [0.02], [[1.0]], ["a"], dtype=jnp.float32)
        assert not caught, caught  # an explicit float32 model says nothing
        term = integrators.LinearModalTerm(np.array([200.0]), np.array([0.02]))  # float64 NumPy data: warns
        sol = jax.eval_shape(lambda: integrators.integrate(term, loads=np.ones((5, 1)), dt_save=1e-3))  # (no compile)
        m = rom.ModalROM([200.0], [0.02], [[1.0]], ["a"], cubic=[[1e6]])  # default dtype: float64 expected
        rom.ModalROM([300.0], [0.02], [[1.0]], ["a"])
    ours = [w for w in caught if w.category is integrators.Float64DisabledWarning]
    assert len(ours) == 1 and "integrate" in str(ours[0].message), [str(w.message) for w in ours]
    assert "rom.configure()" in str(ours[0].message) and ours[0].filename == "<string>", ours[0]
    assert sol.q.dtype == m.omega.dtype == explicit.omega.dtype == jnp.float32

    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        rom.configure(cpu_devices=3)  # the count it already has: nothing to say
        assert not caught, caught
        rom.configure(cpu_devices=2)  # too late: the backend runs with 3
    assert [w.category for w in caught] == [integrators.DeviceConfigurationWarning], caught
    assert "before" in str(caught[0].message) and len(jax.devices("cpu")) == 3
    assert jax.config.jax_enable_x64  # configure(x64=True) still applies after a computation
    print("OK")
    """
)

ROM_FIRST = textwrap.dedent(
    """
    import os
    import rom
    import jax
    import jax.numpy as jnp
    assert "XLA_FLAGS" not in os.environ and not jax.config.jax_enable_x64  # (import jax sets variables of its own)
    rom.configure()  # cpu_devices="auto": ROM_HOST_DEVICES=3 here
    assert len(jax.devices("cpu")) == 3, jax.devices("cpu")
    assert rom.ModalROM([200.0], [0.02], [[1.0]], ["a"]).omega.dtype == jnp.float64
    print("OK")
    """
)


def _fresh(code: str, **env_extra) -> subprocess.CompletedProcess:
    env = {k: v for k, v in os.environ.items()
           if k not in ("XLA_FLAGS", "ROM_HOST_DEVICES", "JAX_ENABLE_X64", "JAX_NUM_CPU_DEVICES")}
    env.update(PYTHONPATH=str(ROOT), JAX_PLATFORMS="cpu", **env_extra)
    return subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=300)


def test_imports_leave_environment_and_jax_config_alone_and_float32_is_announced_once():
    """jax imported first, then every module of the three packages; configure afterwards still sets the count."""
    out = _fresh(FRESH_IMPORTS)
    assert out.returncode == 0 and out.stdout.strip().endswith("OK"), out.stderr[-3000:]


def test_configure_after_importing_rom_first_gives_the_same_devices_and_float64():
    """The other import order than above (there jax came first), the count from ROM_HOST_DEVICES."""
    out = _fresh(ROM_FIRST, ROM_HOST_DEVICES="3")
    assert out.returncode == 0 and out.stdout.strip().endswith("OK"), out.stderr[-3000:]


CACHE_CHECK = """
import jax, jax.numpy as jnp, os
import integrators as itg
itg.configure(cpu_devices=None)
assert not jax.config.jax_compilation_cache_dir, "configure() alone must not switch the cache on"
itg.configure(cpu_devices=None, compilation_cache=True)
where = jax.config.jax_compilation_cache_dir
assert where == os.environ["ROM_CACHE_DIR"], where
assert jax.config.jax_persistent_cache_min_compile_time_secs == 0.0  # every program is kept
f = jax.jit(lambda x: jnp.sin(x @ x.T) + jnp.linalg.solve(x + 3 * jnp.eye(40), x))
f(jnp.ones((40, 40))).block_until_ready()
assert os.listdir(where), "nothing was cached"
itg.configure(cpu_devices=None, compilation_cache=False)
assert not jax.config.jax_compilation_cache_dir
print("OK")
"""


def test_compilation_cache_is_opt_in_goes_to_the_user_folder_and_can_be_switched_off(tmp_path):
    """configure(compilation_cache=True) (what the command line asks) uses ROM_CACHE_DIR; ROM_NO_CACHE=1 wins."""
    env = {"ROM_CACHE_DIR": str(tmp_path / "xla"), "JAX_COMPILATION_CACHE_DIR": ""}
    out = _fresh(CACHE_CHECK, **env)
    assert out.returncode == 0 and out.stdout.strip().endswith("OK"), out.stderr[-3000:]
    off = _fresh("import jax, integrators as itg\nitg.configure(cpu_devices=None, compilation_cache=True)\n"
                 "print('OFF' if not jax.config.jax_compilation_cache_dir else 'ON')", ROM_NO_CACHE="1", **env)
    assert off.returncode == 0 and off.stdout.strip() == "OFF", off.stderr[-3000:]


def _imported_packages(path: Path) -> list[tuple[int, str]]:
    found = []
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            found += [(node.lineno, a.name.split(".")[0]) for a in node.names]
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            found.append((node.lineno, node.module.split(".")[0]))
    return found


def test_imports_point_one_way():
    """integrators <- rom <- identification: integrators imports neither; rom (bar its command line) not
    identification.  Function-local imports count too (the scan walks the whole tree)."""
    violations = []
    for package, banned in (("integrators", {"rom", "identification"}), ("rom", {"identification"})):
        for path in sorted((ROOT / package).rglob("*.py")):
            rel = path.relative_to(ROOT)
            if rel.parts[:2] == ("rom", "cli") or rel == Path("rom/__main__.py"):
                continue  # the command line sits above both packages
            violations += [f"{rel}:{line}: imports {name}" for line, name in _imported_packages(path) if name in banned]
    assert not violations, "\n".join(violations)
    # the scan sees imports: the command line does import identification
    assert any(
        name == "identification" for p in (ROOT / "rom" / "cli").rglob("*.py") for _, name in _imported_packages(p)
    )


def test_ruff_check_passes():
    """The lint rules of pyproject.toml ([tool.ruff]) hold for the whole repository, notebooks included."""
    out = subprocess.run([sys.executable, "-m", "ruff", "check", "--no-cache", "--quiet", str(ROOT)], cwd=ROOT,
                         capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stdout[-3000:] + out.stderr[-2000:]


def test_pyright_passes_on_the_packages():
    """pyright (basedpyright, [tool.pyright] of pyproject.toml, basic mode) finds no error in ``integrators``,
    ``rom`` and ``identification`` (issue 18 point 6); ``tests`` and ``benchmarks`` are not checked."""
    exe = Path(sys.executable).with_name("basedpyright")
    assert exe.exists(), f"{exe} is missing: install the test extra (pip install -e '.[test]')"
    out = subprocess.run([str(exe), "--pythonpath", sys.executable, "integrators", "rom", "identification"],
                         cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert out.returncode == 0 and out.stdout.strip().splitlines()[-1].startswith("0 errors"), (
        out.stdout[-4000:] + out.stderr[-2000:])
