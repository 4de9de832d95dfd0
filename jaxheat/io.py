"""Files that are never half written: one atomic-write helper and one table writer.

Standard library only, so ``jaxheat.deploy`` keeps running on NumPy alone.
"""

from __future__ import annotations

import csv
import io
import json
import os
import tempfile
from pathlib import Path
from typing import Callable, Sequence

TABLE_SUFFIXES = (".csv", ".json", ".md")


def atomic_write(path: str | Path, write: Callable, mode: str = "wb") -> Path:
    """Call ``write(file)`` on a unique temp file beside ``path``, fsync, then rename it over ``path``.

    A crash leaves either the old file or the new one, never a mix; the temp file is
    removed if ``write`` fails.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        os.chmod(tmp, _new_file_mode())  # mkstemp makes 0600; a plain open() would honour the umask
        with os.fdopen(fd, mode) as fh:
            write(fh)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise
    return path


def _new_file_mode() -> int:
    umask = os.umask(0)
    os.umask(umask)
    return 0o666 & ~umask


def atomic_write_bytes(path: str | Path, data: bytes) -> Path:
    return atomic_write(path, lambda fh: fh.write(data))


def atomic_write_text(path: str | Path, text: str) -> Path:
    return atomic_write_bytes(path, text.encode())


def table_text(rows: Sequence[dict], fmt: str, columns: Sequence[str] | None = None) -> str:
    """Rows of dicts as ``csv``, ``json`` or ``md`` (a Markdown table)."""
    columns = list(columns or (rows[0] if rows else []))
    if fmt == "json":
        return json.dumps(list(rows), indent=1)
    if fmt == "csv":
        buf = io.StringIO()
        writer = csv.DictWriter(buf, fieldnames=columns)
        writer.writeheader()
        writer.writerows(rows)
        return buf.getvalue()
    if fmt == "md":
        lines = ["| " + " | ".join(columns) + " |", "|" + "---|" * len(columns)]
        lines += ["| " + " | ".join(str(row[c]) for c in columns) + " |" for row in rows]
        return "\n".join(lines) + "\n"
    raise ValueError(f"table format must be one of csv, json, md, got {fmt!r}")


def write_table(path: str | Path, rows: Sequence[dict], columns: Sequence[str] | None = None) -> Path:
    """Atomically write rows as CSV, JSON or Markdown, chosen by the suffix of ``path``."""
    path = Path(path)
    if path.suffix not in TABLE_SUFFIXES:
        raise ValueError(f"table path must end in {', '.join(TABLE_SUFFIXES)}, got {path}")
    return atomic_write_text(path, table_text(rows, path.suffix[1:], columns))
