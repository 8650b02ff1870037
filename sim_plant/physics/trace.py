"""Recorded simulation samples: named columns of numpy arrays, and their CSV form.

CSV: one header line of column names, then one row per sample, SI units (m, rad, m/s, m/s^2,
rad/s^2, N, A). Columns are ``t`` then sim_plant.physics.model.OUTPUT_COLUMNS, then the road's
velocity and acceleration under each wheel, ``v_r1..4`` and ``a_r1..4``.
"""

from __future__ import annotations

import csv
import math
from dataclasses import dataclass, field
from typing import TextIO

import numpy as np

CSV_NUMBER = "%.10g"
ROWS_PER_WRITE = 8192


def write_rows(fh: TextIO, data: np.ndarray) -> None:
    """The rows of ``data`` as ``np.savetxt(fh, data, fmt="%.10g", delimiter=",")`` writes them,
    character for character, but formatted a block of rows at a time from Python numbers instead
    of one row at a time from numpy scalars (the same ``%`` formatting of the same values)."""
    if data.dtype.kind not in "fiu" or data.ndim != 2 or data.shape[1] == 0:
        np.savetxt(fh, data, fmt=CSV_NUMBER, delimiter=",")
        return
    n_rows, n_cols = data.shape
    row = ",".join([CSV_NUMBER] * n_cols) + "\n"
    for first in range(0, n_rows, ROWS_PER_WRITE):
        block = data[first : first + ROWS_PER_WRITE]
        fh.write((row * len(block)) % tuple(block.ravel().tolist()))


@dataclass
class Trace:
    """Columns of equal length; ``trace["a_g"]`` or ``trace.a_g`` gives one as an array."""

    columns: dict[str, np.ndarray]
    meta: dict[str, str] = field(default_factory=dict)

    def __post_init__(self) -> None:
        lengths = {len(v) for v in self.columns.values()}
        if len(lengths) > 1:
            raise ValueError(f"trace columns differ in length: {sorted(lengths)}")

    def __getitem__(self, name: str) -> np.ndarray:
        try:
            return self.columns[name]
        except KeyError:
            raise KeyError(f"trace has no column {name!r}") from None

    def __getattr__(self, name: str) -> np.ndarray:
        cols = self.__dict__.get("columns")
        if cols is not None and name in cols:
            return cols[name]
        raise AttributeError(name)

    def __contains__(self, name: str) -> bool:
        return name in self.columns

    def __len__(self) -> int:
        return len(next(iter(self.columns.values()))) if self.columns else 0

    @property
    def names(self) -> list[str]:
        return list(self.columns)

    def window(self, start_s: float | None = None, end_s: float | None = None) -> Trace:
        """Samples with start_s <= t <= end_s."""
        t = self["t"]
        keep = np.ones(len(t), dtype=bool)
        if start_s is not None:
            keep &= t >= start_s - 1e-12
        if end_s is not None:
            keep &= t <= end_s + 1e-12
        return Trace({k: v[keep] for k, v in self.columns.items()}, dict(self.meta))

    def to_csv(self, path: str) -> None:
        """Write the trace as CSV (header line, then '%.10g' numbers)."""
        names = self.names
        data = np.column_stack([self.columns[n] for n in names]) if names else np.zeros((0, 0))
        try:
            with open(path, "w", newline="") as fh:
                fh.write(",".join(names) + "\n")
                write_rows(fh, data)
        except OSError as exc:
            raise ValueError(f"cannot write {path}: {exc.strerror}") from None

    @classmethod
    def from_csv(cls, path: str) -> Trace:
        """Read a CSV written by :meth:`to_csv` (or any CSV with a header and numbers)."""
        try:
            with open(path, newline="") as fh:
                reader = csv.reader(fh)
                header = next(reader, None)
                rows = [r for r in reader if r]
        except OSError as exc:
            raise ValueError(f"cannot read {path}: {exc.strerror}") from None
        except (UnicodeDecodeError, csv.Error) as exc:
            raise ValueError(f"{path} is not a readable CSV file ({exc})") from None
        if not header:
            raise ValueError(f"{path} is empty")
        header = [h.strip() for h in header]
        if len(set(header)) != len(header):
            raise ValueError(f"{path}: duplicate column names in the header")
        try:
            data = np.array([[float(c) for c in r] for r in rows], dtype=float)
        except ValueError as exc:
            raise ValueError(f"{path}: non-numeric value ({exc})") from None
        if data.size == 0:
            raise ValueError(f"{path}: no data rows")
        if data.ndim != 2 or data.shape[1] != len(header):
            raise ValueError(f"{path}: rows must have {len(header)} values like the header")
        return cls({h: data[:, k].copy() for k, h in enumerate(header)})

    def summary_dt_s(self) -> float:
        t = self["t"]
        return float(np.median(np.diff(t))) if len(t) > 1 else math.nan


def concat(parts: list[dict[str, np.ndarray]]) -> dict[str, np.ndarray]:
    """Join column dicts of the same names end to end."""
    if not parts:
        return {}
    return {k: np.concatenate([p[k] for p in parts]) for k in parts[0]}
