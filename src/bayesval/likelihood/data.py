"""Reading the observations of one metric (e.g. the relative differences d_x, Eq. 4.1) from a CSV
column, with errors that name the file, the column and the row."""

from __future__ import annotations

import csv
import math
from pathlib import Path

import numpy as np

from bayesval.errors import ParameterError

__all__ = ["read_column"]


def read_column(path: str | Path, column: str) -> np.ndarray:
    """The values of ``column`` in the CSV file ``path`` (first line: header) as a float array.

    An empty cell, text that is not a number, NaN or ±inf raises ParameterError naming the file,
    the column and the data row (1-based; the header is line 1, so data row r is line r + 1).
    """
    path = Path(path)
    source = str(path)
    if not path.is_file():
        raise ParameterError("DATA", source, "file not found")
    with path.open(newline="", encoding="utf-8-sig") as fh:
        reader = csv.reader(fh)
        try:
            header = [h.strip() for h in next(reader)]
        except StopIteration:
            raise ParameterError("DATA", source, "the file is empty (a header line is needed)") from None
        if column not in header:
            raise ParameterError("column", column, f"not in the header {header}", source=source)
        j = header.index(column)
        values: list[float] = []
        for row_number, row in enumerate(reader, start=1):
            if not row or all(not cell.strip() for cell in row):
                continue                                        # blank line
            field = f"{column} (row {row_number}, line {row_number + 1})"
            raw = row[j].strip() if j < len(row) else ""
            if raw == "":
                raise ParameterError(field, raw, "empty cell", source=source)
            try:
                value = float(raw)
            except ValueError:
                raise ParameterError(field, raw, "not a number", source=source) from None
            if not math.isfinite(value):
                raise ParameterError(field, raw, "NaN or infinite values are not allowed", source=source)
            values.append(value)
    if not values:
        raise ParameterError("column", column, "has no data rows", source=source)
    return np.asarray(values, dtype=float)
