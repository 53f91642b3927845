"""Safe output files: written atomically, never overwriting without being told.

Single files: :func:`atomic_write_bytes` / :func:`atomic_write_text` / :func:`save_figure`
(temporary file beside the target, then ``os.replace``).

A command's whole set of outputs: :class:`OutputSet`.  Used as a context manager it
*claims* the command's output folders and files: every write through the functions
above that lands there is checked (a file that existed before this run is replaced
only with ``overwrite``, whatever the caller passed) and held in memory; on leaving
the block without an exception all files are written (first every temporary file,
then the renames) together with a manifest listing them, so a run leaves all of its
outputs or none.  ``plan`` checks the names a command knows up front, before any
computing starts (fail fast).
"""

from __future__ import annotations

import contextvars
import datetime as _dt
import hashlib
import json
import os
import tempfile
from pathlib import Path
from typing import Iterable, Optional

_ACTIVE: contextvars.ContextVar = contextvars.ContextVar("rom_output_set", default=None)


def check_writable(path, overwrite: bool) -> Path:
    """``path`` as a Path if it may be written: not a directory, not existing unless ``overwrite``."""
    path = Path(path)
    if path.is_dir():
        raise IsADirectoryError(f"{path} is a directory, expected a file path")
    if path.exists() and not overwrite:
        raise FileExistsError(f"{path} exists; pass overwrite=True (CLI: --overwrite) to replace it")
    for parent in path.parents:
        if parent.exists():
            if not parent.is_dir():
                raise NotADirectoryError(f"{path}: {parent} is a file, not a folder")
            break
    return path


def _write_now(path: Path, data: bytes) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "wb") as fh:
            fh.write(data)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise
    return path


def atomic_write_bytes(path, data: bytes, overwrite: bool = False) -> Path:
    """Write to a temporary file beside ``path`` and rename it into place.

    Inside an active :class:`OutputSet` that claims ``path`` the file is checked and
    held until the set commits (all outputs of a run together).
    """
    active = _ACTIVE.get()
    if active is not None and active.claims(path):
        return active.stage(path, data, overwrite)
    path = check_writable(path, overwrite)
    return _write_now(path, data)


def atomic_write_text(path, text: str, overwrite: bool = False) -> Path:
    return atomic_write_bytes(path, text.encode("utf-8"), overwrite)


def save_figure(fig, path, overwrite: bool = False, dpi: int = 120) -> Path:
    """Save a matplotlib figure atomically (format from the suffix)."""
    import io

    path = Path(path)
    buf = io.BytesIO()
    fig.savefig(buf, format=path.suffix.lstrip(".") or "png", dpi=dpi, bbox_inches="tight")
    return atomic_write_bytes(path, buf.getvalue(), overwrite)


def _key(path) -> Path:
    return Path(os.path.abspath(path))


def package_version() -> str:
    try:
        from importlib.metadata import version

        return version("modal-rom")
    except Exception:  # not installed (PYTHONPATH checkout): the source tree's version
        return "0.1.0+source"


class OutputSet:
    """All outputs of one run: checked up front, held, written together with a manifest.

    Args:
        folders: output folders; every file written under them belongs to the run.
        files: single output files (outside the folders).
        overwrite: replace files that existed before the run (the CLI's ``--overwrite``).
        manifest: path of the manifest JSON (``None``: none); it lists each file
            with its size and SHA-256 and which earlier files the run replaced.
        command: recorded in the manifest.
        exclude: sub-folders of ``folders`` written directly (e.g. a sweep's
            resumable chunk files, which must survive an interruption).
    """

    def __init__(self, folders: Iterable = (), files: Iterable = (), *, overwrite: bool = False,
                 manifest=None, command: str = "", exclude: Iterable = ()):
        self.folders = [_key(f) for f in folders]
        self.exclude = [_key(f) for f in exclude]
        self.overwrite = bool(overwrite)
        self.manifest = None if manifest is None else _key(manifest)
        self.command = command
        self.files = {_key(f) for f in files}
        self._staged: dict[Path, bytes] = {}
        self._existed: dict[Path, bool] = {}
        self._token = None
        self.written: list[Path] = []
        for f in self.folders:
            if f.exists() and not f.is_dir():
                raise NotADirectoryError(f"{f} exists and is a file, expected an output folder")
        self.plan(*self.files)

    # -- claiming and checking ---------------------------------------------------------------
    def claims(self, path) -> bool:
        p = _key(path)
        if any(p == e or e in p.parents for e in self.exclude):
            return False
        return p in self.files or p == self.manifest or any(f in p.parents for f in self.folders)

    def plan(self, *paths) -> None:
        """Check output paths before any computing: refuse a directory or, without overwrite, an existing file."""
        for path in paths:
            p = _key(path)
            check_writable(p, self.overwrite)
            self._existed.setdefault(p, p.exists())

    def existing(self) -> list[Path]:
        """Planned outputs that exist now (what ``overwrite`` will replace)."""
        return sorted(p for p, e in self._existed.items() if e)

    def stage(self, path, data: bytes, overwrite: bool = False) -> Path:
        p = _key(path)
        if p in self._staged and not overwrite:
            raise FileExistsError(f"{path} is written twice in one run")
        if p not in self._staged:
            # a file from before this run is replaced only when the run was told to, whatever the caller says
            check_writable(p, self.overwrite)
            self._existed.setdefault(p, p.exists())
        self._staged[p] = bytes(data)
        return Path(path)

    # -- committing --------------------------------------------------------------------------
    def _manifest_bytes(self) -> bytes:
        assert self.manifest is not None  # commit writes a manifest only when one was asked for
        base = self.manifest.parent
        entries = []
        for p, data in sorted(self._staged.items()):
            try:
                name = str(p.relative_to(base))
            except ValueError:
                name = str(p)
            entries.append({"path": name, "bytes": len(data), "sha256": hashlib.sha256(data).hexdigest(),
                            "replaced_existing": bool(self._existed.get(p, False))})
        doc = {"format": "rom-run-manifest/1", "command": self.command, "version": package_version(),
               "written_utc": _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds"), "files": entries}
        return (json.dumps(doc, indent=1) + "\n").encode()

    def commit(self) -> list[Path]:
        """Write every held file (temporary files first, then the renames) and the manifest."""
        staged = dict(self._staged)
        if self.manifest is not None:
            staged[self.manifest] = self._manifest_bytes()
        temps: list[tuple[str, Path]] = []
        try:
            for p, data in staged.items():
                p.parent.mkdir(parents=True, exist_ok=True)
                fd, tmp = tempfile.mkstemp(prefix=f".{p.name}.", suffix=".tmp", dir=p.parent)
                temps.append((tmp, p))
                with os.fdopen(fd, "wb") as fh:
                    fh.write(data)
                    fh.flush()
                    os.fsync(fh.fileno())
        except BaseException:
            for tmp, _ in temps:
                if os.path.exists(tmp):
                    os.unlink(tmp)
            raise
        done: list[Path] = []
        try:
            # the manifest last: it exists only when every file it lists does
            for tmp, p in sorted(temps, key=lambda tp: tp[1] == self.manifest):
                os.replace(tmp, p)
                done.append(p)
        except BaseException:
            for tmp, _ in temps:
                if os.path.exists(tmp):
                    os.unlink(tmp)
            for p in done:  # new files go again; replaced ones cannot come back
                if not self._existed.get(p, False) and p.exists():
                    p.unlink()
            raise
        self.written = done
        self._staged.clear()
        return done

    def __enter__(self) -> "OutputSet":
        if self.manifest is not None:
            self.plan(self.manifest)  # after the outputs, so that a refusal names the output first
        self._token = _ACTIVE.set(self)
        return self

    def __exit__(self, exc_type, exc, tb) -> bool:
        assert self._token is not None  # set by __enter__
        _ACTIVE.reset(self._token)
        if exc_type is None:
            self.commit()
        else:
            self._staged.clear()
        return False


def active_output_set() -> Optional[OutputSet]:
    return _ACTIVE.get()
