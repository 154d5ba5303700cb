"""A command's output folder: checked before any work, written whole or not at all.

:class:`StagedOutput` checks ``--out`` at once (not a file, not an empty name, a writable
place), lets the command write into a fresh hidden sibling folder, adds the manifest
``run.json`` (command line, problem file and its hash, package version, times, files) and
only then swaps the folder in: a reader finds the previous complete run or the new one, never
a mix, and an interrupted or failed run leaves the previous folder as it was. A folder is only
replaced if it is empty or an earlier elevdesign output (it holds a ``run.json``): anything
else is refused, so no unrelated file is ever deleted.
"""

from __future__ import annotations

import hashlib
import os
import shutil
import sys
import tempfile
import time
from collections.abc import Callable, Sequence
from datetime import UTC, datetime
from pathlib import Path
from types import TracebackType

from .atomic_io import write_json_atomic
from .errors import ElevdesignError

__all__ = ["StagedOutput", "OutputDirError", "MANIFEST", "package_version", "file_sha256",
           "manifest_record", "utc_now", "check_output_dir"]

#: the manifest every output folder holds
MANIFEST = "run.json"


class OutputDirError(ElevdesignError, ValueError):
    """``--out`` names a place the command cannot (or must not) write its folder to."""


def package_version() -> str:
    """The installed elevdesign version (``"unknown"`` outside an installation)."""
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version("elevdesign")
    except PackageNotFoundError:  # pragma: no cover - running from a source tree
        return "unknown"


def file_sha256(path: str | os.PathLike[str]) -> str:
    """SHA-256 of a file's bytes (hex).

    Parameters
    ----------
    path : path-like
        The file.
    """
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


def utc_now() -> str:
    """The time now, ISO 8601 UTC to the second."""
    return datetime.now(UTC).isoformat(timespec="seconds")


def check_output_dir(out: str | os.PathLike[str]) -> Path:
    """Refuse an output folder the command could not write or must not replace.

    Parameters
    ----------
    out : path-like
        The ``--out`` argument.

    Returns
    -------
    pathlib.Path
        The folder, absolute.

    Raises
    ------
    OutputDirError
        Empty name, an existing file, a folder that is not an earlier elevdesign output and
        not empty, or a place without write permission.
    """
    if str(out).strip() == "":
        raise OutputDirError("--out: the folder name is empty; give a folder, e.g. "
                             "--out results/run1")
    target = Path(out).expanduser().absolute()
    if target.exists() and not target.is_dir():
        raise OutputDirError(f"--out {out}: exists and is a file, not a folder; choose a "
                             "folder name")
    if target.is_dir() and any(target.iterdir()) and not (target / MANIFEST).is_file():
        raise OutputDirError(f"--out {out}: the folder exists, is not empty and is not an "
                             f"elevdesign output (it has no {MANIFEST}); its files would be "
                             "replaced: choose a new or empty folder, or delete it")
    if target.parent == target:
        raise OutputDirError(f"--out {out}: a file-system root cannot be replaced; choose a "
                             "folder inside it")
    existing = target.parent
    while not existing.exists():
        existing = existing.parent
    if not existing.is_dir() or not os.access(existing, os.W_OK | os.X_OK):
        raise OutputDirError(f"--out {out}: cannot create it: {existing} is not a writable "
                             "folder")
    return target


def manifest_record(argv: Sequence[str], problem_path: str | os.PathLike[str] | None,
                    overrides: Sequence[str], started_utc: str, wall_time_s: float,
                    files: Sequence[str]) -> dict:
    """The run manifest (what ``run.json`` holds), finished now.

    Parameters
    ----------
    argv : sequence of str
        The command line.
    problem_path : path-like or None
        The problem file (hashed).
    overrides : sequence of str
        The ``--set`` arguments.
    started_utc : str
        Start time, ISO 8601 UTC.
    wall_time_s : float
        Duration of the run, s.
    files : sequence of str
        Files written, relative to the output folder.
    """
    path = None if problem_path is None else Path(problem_path)
    return {"command": list(argv), "elevdesign_version": package_version(),
            "python": sys.version.split()[0],
            "problem_file": None if path is None else str(path),
            "problem_sha256": None if path is None or not path.is_file() else file_sha256(path),
            "overrides": list(overrides), "started_utc": started_utc,
            "finished_utc": utc_now(), "wall_time_s": round(wall_time_s, 3),
            "files": sorted(files)}


class StagedOutput:
    """Stage a command's output folder (module docstring).

    Parameters
    ----------
    out : path-like
        The folder the command's files end up in (``--out``); checked at once.
    argv : sequence of str
        The command line, for the manifest.
    problem_path : path-like, optional
        The problem file, hashed into the manifest.
    overrides : sequence of str
        The ``--set`` arguments, for the manifest.

    Examples
    --------
    >>> with StagedOutput(out, argv) as stage:      # doctest: +SKIP
    ...     paths = write_design(report, stage.path)
    ...     stage.commit(paths)
    """

    def __init__(self, out: str | os.PathLike[str], argv: Sequence[str],
                 problem_path: str | os.PathLike[str] | None = None,
                 overrides: Sequence[str] = ()) -> None:
        self.target = check_output_dir(out)
        self.argv = list(argv)
        self.problem_path = None if problem_path is None else Path(problem_path)
        self.overrides = list(overrides)
        self.started = utc_now()
        self._t0 = time.perf_counter()
        self.path: Path | None = None
        self.committed = False

    def __enter__(self) -> StagedOutput:
        self.target.parent.mkdir(parents=True, exist_ok=True)
        self.path = Path(tempfile.mkdtemp(prefix=f".{self.target.name}.staging-",
                                          dir=self.target.parent))
        return self

    def final(self, path: str | os.PathLike[str]) -> Path:
        """Where a file written into the staging folder ends up.

        Parameters
        ----------
        path : path-like
            A path inside :attr:`path`.
        """
        assert self.path is not None
        return self.target / Path(path).relative_to(self.path)

    def commit(self, written: Sequence[str | os.PathLike[str]],
               finish: Callable[[Path, dict], Path | None] | None = None) -> list[Path]:
        """Write the manifest (and, if given, ``finish``'s file) and swap the staged folder
        in; return the final paths.

        Parameters
        ----------
        written : sequence of path-like
            The files the command wrote into :attr:`path`.
        finish : callable, optional
            ``finish(folder, manifest) -> path or None``: one more file made from the
            finished folder and its manifest (the HTML report), written before the swap; the
            manifest lists it (None: no file was made).
        """
        assert self.path is not None
        files = sorted(str(Path(p).relative_to(self.path)) for p in written)
        manifest = manifest_record(self.argv, self.problem_path, self.overrides, self.started,
                                   time.perf_counter() - self._t0, files)
        made = None if finish is None else finish(self.path, manifest)
        if made is not None:
            files = sorted({*files, str(Path(made).relative_to(self.path))})
            manifest["files"] = files
        write_json_atomic(self.path / MANIFEST, manifest)
        check_output_dir(self.target)        # still ours to replace (nothing moved in since)
        old = None
        if self.target.exists():
            old = Path(tempfile.mkdtemp(prefix=f".{self.target.name}.old-",
                                        dir=self.target.parent))
            os.rmdir(old)
            os.rename(self.target, old)
        os.rename(self.path, self.target)
        self.committed = True
        if old is not None:
            shutil.rmtree(old, ignore_errors=True)
        return [self.target / f for f in files] + [self.target / MANIFEST]

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        if not self.committed and self.path is not None:
            shutil.rmtree(self.path, ignore_errors=True)
