"""The study folder of a Monte Carlo run: its manifest and one Parquet file per chunk.

Layout of ``DIR``::

    study.json                  what the study is (problem hash, controller, seed, chunking,
                                samples, package version): a resume must match it
    chunks/chunk_<start>_<count>.parquet
                                one row per sample of samples start .. start+count-1,
                                written atomically (temp file + rename) as each chunk ends

A killed run leaves only complete chunk files; ``--resume`` skips them. Results do not depend
on the chunking (sample ``i`` draws from ``(seed, i)`` alone), but a resume keeps the chunk
size of the study so that every file is a whole chunk of it.
"""

from __future__ import annotations

import io
import json
import os
from collections.abc import Mapping
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from ..atomic_io import write_bytes_atomic, write_json_atomic
from ..run_output import OutputDirError

__all__ = ["StudyIdentity", "StudyStore", "StudyMismatchError", "chunk_plan"]

STUDY_FILE = "study.json"
CHUNK_DIR = "chunks"


class StudyMismatchError(OutputDirError):
    """The folder holds another study (or no study) than the one asked to resume."""


@dataclass(frozen=True)
class StudyIdentity:
    """What makes two runs the same study (a resume must agree on every field)."""

    problem_sha256: str
    controller: str
    seed: int
    chunk_size: int
    samples: int
    package_version: str

    def to_dict(self) -> dict[str, Any]:
        """Fields as a dict."""
        return asdict(self)


def chunk_plan(samples: int, chunk_size: int) -> list[tuple[int, int]]:
    """``(start, count)`` of every chunk of a study of ``samples`` samples.

    Parameters
    ----------
    samples : int
        Number of samples.
    chunk_size : int
        Samples per chunk (the last chunk may be shorter).
    """
    return [(s, min(chunk_size, samples - s)) for s in range(0, samples, chunk_size)]


class StudyStore:
    """Reads and writes one study folder.

    Parameters
    ----------
    folder : path-like
        The study folder (``--out``).
    """

    def __init__(self, folder: str | os.PathLike[str]) -> None:
        self.folder = Path(folder)

    @property
    def chunk_folder(self) -> Path:
        """Where the chunk files live."""
        return self.folder / CHUNK_DIR

    def chunk_path(self, start: int, count: int) -> Path:
        """File of the chunk of samples ``start .. start + count - 1``.

        Parameters
        ----------
        start, count : int
            First sample and number of samples of the chunk.
        """
        return self.chunk_folder / f"chunk_{start:010d}_{count:07d}.parquet"

    def identity(self) -> StudyIdentity | None:
        """The study recorded in the folder, or None if there is none."""
        path = self.folder / STUDY_FILE
        if not path.is_file():
            return None
        try:
            return StudyIdentity(**json.loads(path.read_text())["identity"])
        except (ValueError, KeyError, TypeError) as exc:
            raise StudyMismatchError(f"{path}: not a readable study manifest ({exc})") from exc

    def start(self, identity: StudyIdentity, resume: bool, extra: Mapping[str, Any]) -> None:
        """Begin (or resume) the study in the folder.

        Parameters
        ----------
        identity : StudyIdentity
            The study to run.
        resume : bool
            Continue the study the folder holds (it must be the same study).
        extra : mapping
            More to record in the manifest (command line, population...).

        Raises
        ------
        StudyMismatchError
            A resume of a different study or of none; a new study in a folder that is
            not empty.
        """
        recorded = self.identity()
        if resume:
            if recorded is None:
                raise StudyMismatchError(f"--resume: {self.folder} holds no study ({STUDY_FILE} "
                                    "missing); run without --resume to start one")
            if recorded != identity:
                diff = [f"{k}: folder {v!r}, now {identity.to_dict()[k]!r}"
                        for k, v in recorded.to_dict().items() if identity.to_dict()[k] != v]
                raise StudyMismatchError(f"--resume: {self.folder} holds a different study ("
                                    + "; ".join(diff) + "); use a new --out folder, or the "
                                    "same problem file, controller, seed, samples and chunk size")
            return
        if self.folder.exists() and any(self.folder.iterdir()):
            what = "a study" if recorded is not None else "files"
            raise StudyMismatchError(f"--out {self.folder} already holds {what}; add --resume to "
                                "continue that study, or choose an empty or new folder")
        self.chunk_folder.mkdir(parents=True, exist_ok=True)
        write_json_atomic(self.folder / STUDY_FILE, {"identity": identity.to_dict(), **extra})

    def done(self) -> set[tuple[int, int]]:
        """Chunks whose file is complete (readable with the expected rows)."""
        finished = set()
        if not self.chunk_folder.is_dir():
            return finished
        for path in self.chunk_folder.glob("chunk_*.parquet"):
            try:
                start, count = (int(v) for v in path.stem.split("_")[1:3])
                if pq.read_metadata(path).num_rows == count:
                    finished.add((start, count))
            except (ValueError, OSError, pa.ArrowException):
                continue               # not one of ours, or damaged: recomputed
        return finished

    def write_chunk(self, start: int, count: int, columns: Mapping[str, np.ndarray]) -> Path:
        """Write one chunk's rows atomically.

        Parameters
        ----------
        start, count : int
            The chunk.
        columns : mapping of str to numpy.ndarray
            One array of ``count`` values per column.
        """
        table = pa.table({k: np.asarray(v) for k, v in columns.items()})
        if table.num_rows != count:
            raise ValueError(f"chunk {start}: {table.num_rows} rows, expected {count}")
        sink = io.BytesIO()
        pq.write_table(table, sink)
        return write_bytes_atomic(self.chunk_path(start, count), sink.getvalue())

    def read(self, plan: list[tuple[int, int]]) -> dict[str, np.ndarray]:
        """Every row of the chunks of ``plan``, in sample order.

        Parameters
        ----------
        plan : list of (int, int)
            The study's chunks (all must be done).
        """
        tables = [pq.read_table(self.chunk_path(s, c)) for s, c in plan]
        table = pa.concat_tables(tables)
        return {name: table.column(name).to_numpy() for name in table.column_names}
