"""The project's CSV tables: an optional one-line ``#`` description, a header, the rows.

One writer and one reader for every table the commands write and gather (the validation
table, the order-share and single-dominance tables, the summary's tables), so the layout and
the number format (floats as ``%.6g``) are decided here only.
"""

from __future__ import annotations

import csv

from scatterlib.errors import ScatterlibError


def write(path, columns, rows, comment: str | None = None) -> None:
    """Write ``rows`` (dicts) under the header ``columns``; keys outside ``columns`` are left
    out, floats written as ``%.6g``, ``comment`` as a first ``# ...`` line."""
    with open(path, "w", newline="") as fh:
        if comment:
            fh.write(f"# {comment}\n")
        w = csv.DictWriter(fh, fieldnames=list(columns), extrasaction="ignore")
        w.writeheader()
        for row in rows:
            w.writerow({k: (f"{v:.6g}" if isinstance(v, float) else v) for k, v in row.items()})


def read(path, header=None) -> tuple[list[str], list[dict]]:
    """(header, rows as dicts of strings) of a table written by :func:`write`.

    Raises:
        ScatterlibError: ``header`` is given and the file's columns differ from it.
    """
    with open(path, newline="") as fh:
        reader = csv.DictReader(line for line in fh if not line.startswith("#"))
        if header is not None and list(reader.fieldnames or []) != header:
            raise ScatterlibError(f"{path}: columns differ from the other tables of its kind")
        return list(reader.fieldnames or []), list(reader)
