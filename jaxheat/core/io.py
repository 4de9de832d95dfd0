"""Files that are never half written: one atomic-write helper and one table writer.

Standard library only, so ``jaxheat.policy.deploy`` keeps running on NumPy alone.
"""

from __future__ import annotations

import csv
import errno
import io
import json
import os
import tempfile
from contextlib import contextmanager
from pathlib import Path
from typing import Callable, Iterator, Sequence

TABLE_SUFFIXES = (".csv", ".json", ".md")


def atomic_write(path: str | Path, write: Callable, mode: str = "wb") -> Path:
    """Call ``write(file)`` on a unique temp file beside ``path``, fsync, then rename it over ``path``.

    A crash leaves either the old file or the new one, never a mix; the temp file is
    removed if ``write`` fails.
    """
    path = Path(path)
    if path.is_dir():
        raise IsADirectoryError(errno.EISDIR, "is a directory, not a file name", str(path))
    for parent in path.parents:
        if parent.exists():
            if not parent.is_dir():
                raise NotADirectoryError(errno.ENOTDIR, f"{parent} is a file, not a folder", str(path))
            break
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    except OSError as err:  # name the file asked for, not the temp file
        raise type(err)(err.errno, err.strerror, str(path)) from None
    try:
        os.chmod(tmp, _new_file_mode())  # mkstemp makes 0600; a plain open() would honour the umask
        with os.fdopen(fd, mode) as fh:
            write(fh)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException as err:
        if os.path.exists(tmp):
            os.unlink(tmp)
        if isinstance(err, OSError) and err.errno is not None:  # a full disk, say: the old file is kept
            raise type(err)(err.errno, err.strerror, str(path)) from None
        raise
    return path


def check_output_path(path: str | Path) -> Path:
    """An output file a user named (``--out``): its folder must exist (it is not created, so a
    typo never makes folders, at the file system's root or anywhere) and it is not a folder."""
    path = Path(path)
    if path.is_dir():
        raise IsADirectoryError(errno.EISDIR, "is a directory, not a file name", str(path))
    parent = path.parent
    if not parent.exists():
        raise FileNotFoundError(errno.ENOENT, f"its folder {parent} does not exist (create it first)", str(path))
    if not parent.is_dir():
        raise NotADirectoryError(errno.ENOTDIR, f"{parent} is a file, not a folder", str(path))
    _check_writable(parent, path)
    return path


def check_output_folder(folder: str | Path) -> Path:
    """An output folder a user named (``--out``, ``--runs-dir``), checked before any work: it
    is not a file, and it (or, where it is still to be made, the nearest folder above it)
    can be written."""
    folder = Path(folder)
    if folder.exists() and not folder.is_dir():
        raise NotADirectoryError(errno.ENOTDIR, "is a file, not a folder", str(folder))
    existing = next((p for p in (folder, *folder.parents) if p.exists()), Path("."))
    if not existing.is_dir():
        raise NotADirectoryError(errno.ENOTDIR, f"{existing} is a file, not a folder", str(folder))
    _check_writable(existing, folder)
    return folder


def _check_writable(folder: Path, named: Path) -> None:
    """A file can be made in ``folder`` (tried: permissions, read-only mounts and quotas say
    what os.access does not)."""
    import tempfile

    try:
        fd, probe = tempfile.mkstemp(dir=folder, prefix=".jaxheat-probe-")
    except OSError as err:
        raise PermissionError(
            errno.EACCES, f"its folder {folder} cannot be written ({err.strerror or err})", str(named)
        ) from None
    os.close(fd)
    os.unlink(probe)


def os_error_text(err: OSError) -> str:
    """An OS error as one line that names the path: ``cannot write out/x.csv: Permission denied``."""
    path = err.filename2 if getattr(err, "filename2", None) is not None else err.filename
    reason = err.strerror or str(err)
    return f"{path}: {reason}" if path is not None else reason


class FolderInUse(RuntimeError):
    """Another process holds the lock on a folder."""


LOCK_NAME = ".lock"


@contextmanager
def folder_lock(folder: str | Path, what: str = "folder") -> Iterator[Path]:
    """Hold an exclusive, non-blocking lock on ``folder`` (its ``.lock`` file) for the block.

    A second holder, in this process or another, gets :class:`FolderInUse` at once. The
    operating system drops the lock when the process dies, so a killed run never leaves
    its folder locked.
    """
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    fh = open(folder / LOCK_NAME, "a+")
    try:
        try:
            _lock(fh)
        except OSError:
            fh.seek(0)
            holder = fh.read().strip() or "unknown"
            raise FolderInUse(
                f"{what} {folder} is in use by another process (pid {holder}); "
                f"wait for it to finish or choose another folder"
            ) from None
        fh.seek(0)
        fh.truncate()
        fh.write(str(os.getpid()))
        fh.flush()
        yield folder
    finally:
        fh.close()  # closing the file releases the lock


def _lock(fh) -> None:
    try:
        import fcntl
    except ImportError:  # Windows
        import msvcrt

        fh.seek(0)
        msvcrt.locking(fh.fileno(), msvcrt.LK_NBLCK, 1)
        return
    fcntl.flock(fh.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)


def remove_stale_temp_files(folder: str | Path) -> list[Path]:
    """Remove temp files that :func:`atomic_write` left behind when a process was killed
    mid-write. Call it only while holding the folder's lock."""
    removed = []
    for tmp in Path(folder).glob(".*.tmp"):
        tmp.unlink(missing_ok=True)
        removed.append(tmp)
    return removed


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


def trajectory_text(rows: Sequence[dict]) -> str:
    """One episode as a fixed-width table: rows of ``step, steps_left, temp_c, action, reward``
    (the last row, the state at the deadline, has ``action`` and ``reward`` None)."""
    lines = [f"{'step':>4} {'steps_left':>10} {'temp_c':>8} {'action':>6} {'reward':>9}"]
    for row in rows:
        tail = "" if row["action"] is None else f" {row['action']:>6} {row['reward']:>9.5f}"
        lines.append(f"{row['step']:>4} {row['steps_left']:>10} {row['temp_c']:>8.3f}{tail}")
    return "\n".join(lines) + "\n"


def write_table(path: str | Path, rows: Sequence[dict], columns: Sequence[str] | None = None) -> Path:
    """Atomically write rows as CSV, JSON or Markdown, chosen by the suffix of ``path``."""
    path = Path(path)
    if path.suffix not in TABLE_SUFFIXES:
        raise ValueError(f"table path must end in {', '.join(TABLE_SUFFIXES)}, got {path}")
    return atomic_write_text(path, table_text(rows, path.suffix[1:], columns))


def totals_text(elec_wh: float, heat_wh: float, draw_l: float, cold_l: float) -> str:
    """One run's totals as ``jaxheat evaluate --tasks`` and ``jaxheat control --replay-week``
    both print them, so that the two can be compared as printed."""
    return (
        f"{elec_wh / 1000:.3f} kWh metered, {heat_wh / 1000:.3f} kWh delivered, {draw_l:.1f} L drawn, "
        f"{cold_l:.2f} L served below t_min_c"
    )
