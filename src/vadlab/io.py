"""Files and folders: never write into a folder vadlab did not make, never lose results.

* **Marker.** Every command that writes a folder puts a marker file ``.vadlab`` in it naming
  the command (``simulate``, ``study`` ...).  A non-empty folder without the matching marker
  is *foreign* and refused, so a typo in ``--out`` cannot overwrite someone's data.
* **Lock.** :func:`output_lock` holds an exclusive lock (``filelock``) on an output folder
  for the life of a run: a second process writing the same folder gets a one-line error
  naming it instead of mixing its numbers into the first one's.
* **Atomic writes.** Every output file is written to a temporary file with a unique name
  beside it (``.<name>.<random>.vadlab.tmp``: two processes never share one, and a user's
  own ``*.tmp`` files are never mistaken for vadlab's) and renamed into place
  (:func:`atomic_path` and the ``write_*`` helpers), so a crash, a kill or a full disk
  leaves the previous good file, never a truncated one; the temporary file is removed on
  any failure.  A failed write (no space left, no permission) is a one-line
  :class:`~vadlab.errors.InputError` naming ``out``.  Files get the mode the process umask
  gives a new file (``0666 & ~umask``, e.g. 0644 or 0664 for a lab group), not the 0600 of
  a private temporary file.
* **Output files.** :func:`check_out_file` refuses, before any work, an ``--out`` file that
  is a folder, has a name that cannot be recorded, or exists and was not written by the
  command (so a typo cannot replace someone's data).
* **Inputs.** :func:`read_toml` turns every failure of a TOML file into one line;
  :func:`read_input` reads an input file once and returns its bytes with their SHA-256,
  so that what a run uses and the fingerprint it records come from the same read
  (:func:`parse_toml` parses those bytes); :func:`file_sha256` fingerprints a file so a
  resume can tell that it changed.
* **Size.** :func:`check_memory` refuses up front a run whose arrays cannot fit in memory.
"""

from __future__ import annotations

import errno
import hashlib
import os
import tempfile
import threading
import tomllib
from contextlib import contextmanager
from pathlib import Path
from typing import Iterator

import filelock
import pyarrow as pa
import pyarrow.parquet as pq

from vadlab.errors import InputError

MARKER = ".vadlab"
LOCK_NAME = ".vadlab.lock"
#: Names vadlab's own bookkeeping leaves in a folder (not "content" of the folder).
_BOOKKEEPING = (MARKER, LOCK_NAME)
#: Suffix of the temporary files of :func:`atomic_path` (vadlab's own, not any ``*.tmp``).
_TMP_SUFFIX = ".vadlab.tmp"

_held: dict[str, list] = {}          # folder -> [FileLock, depth] held by this process
_held_guard = threading.Lock()


def describe_path(path: str | os.PathLike) -> str:
    """``path`` as printable text (bytes of a name that is not valid UTF-8 escaped)."""
    return os.fsdecode(os.fspath(path)).encode("utf-8", "backslashreplace").decode("utf-8")


def _has_surrogates(text: str) -> bool:
    try:
        text.encode("utf-8")
    except UnicodeEncodeError:
        return True
    return False


def check_out_name(path: str | os.PathLike, field: str = "out") -> Path:
    """Refuse an output name that is not valid UTF-8 (it could not be recorded in
    config.toml, the report or a rerun command)."""
    text = os.fspath(path)
    if isinstance(text, bytes):
        text = os.fsdecode(text)
    if _has_surrogates(text):
        raise InputError(f"{field}: the name {describe_path(text)!r} is not valid UTF-8; "
                         "choose a UTF-8 name")
    if not text.strip():
        raise InputError(f"{field}: empty name")
    return Path(text)


def is_tmp_name(name: str) -> bool:
    """True for the temporary files of :func:`atomic_path` (``.<name>.<random>.vadlab.tmp``;
    a user's ``.mine.tmp`` is not one)."""
    return name.startswith(".") and name.endswith(_TMP_SUFFIX)


def prepare_output_dir(path: str | os.PathLike, kind: str, overwrite: bool = True) -> Path:
    """Create (or reuse) an output folder for command ``kind``.

    Parameters
    ----------
    path : path-like
        The folder.
    kind : str
        The command writing it.
    overwrite : bool
        If False, an existing folder of the same kind is refused too.

    Raises
    ------
    InputError
        If ``path`` is a file, not writable, or a non-empty folder vadlab did not write.
    """
    out = check_out_name(path)
    check_foreign(out, kind)
    if out.exists() and not overwrite and folder_content(out):
        raise InputError(f"out: {out} already holds results; use --resume or another folder")
    try:
        out.mkdir(parents=True, exist_ok=True)
        marker = out / MARKER
        if not marker.is_file() or marker.read_text().strip() != kind:
            write_text(marker, kind + "\n")
    except OSError as exc:
        raise write_error(out, exc) from None
    return out


def folder_content(out: Path) -> list[Path]:
    """Entries of ``out`` other than vadlab's bookkeeping (marker, lock, temporary files)."""
    return [e for e in out.iterdir() if e.name not in _BOOKKEEPING and not is_tmp_name(e.name)]


def check_foreign(path: str | os.PathLike, kind: str) -> None:
    """Refuse a file, an unwritable folder, or a non-empty folder not written by ``kind``."""
    out = Path(path)
    if out.exists() and not out.is_dir():
        raise InputError(f"out: {out} exists and is not a folder")
    if not out.exists():
        return
    if not os.access(out, os.R_OK | os.W_OK | os.X_OK):
        raise InputError(f"out: {out} is not readable and writable")
    if folder_content(out):
        marker = out / MARKER
        owner = marker.read_text().strip() if marker.is_file() else None
        if owner != kind:
            what = f"was written by 'vadlab {owner}'" if owner else "was not written by vadlab"
            raise InputError(f"out: {out} is not empty and {what}; choose another folder")


@contextmanager
def output_lock(path: str | os.PathLike, kind: str | None = None) -> Iterator[Path]:
    """Hold the exclusive lock of output folder ``path`` for the ``with`` block.

    The folder is created if needed (after the foreign-folder check when ``kind`` is
    given).  The lock is re-entrant within one process (a CLI command and the workflow it
    calls may both take it) and exclusive between processes.

    Raises
    ------
    InputError
        If another process holds the lock (one line naming the folder), or the folder
        cannot be created.
    """
    out = check_out_name(path)
    if kind is not None:
        check_foreign(out, kind)
    created = not out.exists()
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise write_error(out, exc) from None
    key = str(out.resolve())
    with _held_guard:
        entry = _held.get(key)
        if entry is not None:
            entry[1] += 1
        else:
            lock = filelock.FileLock(str(out / LOCK_NAME), timeout=0)
            try:
                lock.acquire(timeout=0)
            except filelock.Timeout:
                raise InputError(f"out: {out} is in use by another vadlab process; wait for it "
                                 "to finish or choose another folder") from None
            except OSError as exc:
                raise write_error(out / LOCK_NAME, exc) from None
            entry = _held[key] = [lock, 1, created]
    try:
        yield out
    finally:
        with _held_guard:
            entry[1] -= 1
            if entry[1] == 0:
                del _held[key]
                _release(out, entry[0], entry[2])


def _release(out: Path, lock, created: bool) -> None:
    """Release the lock; a folder this lock created and nothing filled (the command failed
    before writing) is removed again rather than left behind empty."""
    empty = created and not (out / MARKER).exists() and not folder_content(out)
    lock.release()
    if empty:
        try:
            (out / LOCK_NAME).unlink(missing_ok=True)
            out.rmdir()
        except OSError:       # someone else's file appeared meanwhile: leave the folder
            pass


def holds_lock(path: str | os.PathLike) -> bool:
    """True if this process holds the lock of folder ``path``."""
    return str(Path(path).resolve()) in _held


# --- atomic writes ---------------------------------------------------------------------

def write_error(path, exc: OSError) -> InputError:
    """A one-line :class:`InputError` for a failed write of ``path``."""
    where = describe_path(path)
    if exc.errno in (errno.ENOSPC, errno.EDQUOT):
        return InputError(f"out: no space left on the device writing {where}; free some space "
                          "or choose another folder (nothing was replaced)")
    if exc.errno in (errno.EACCES, errno.EPERM, errno.EROFS):
        return InputError(f"out: cannot write {where} (permission denied)")
    return InputError(f"out: cannot write {where} ({exc.strerror or exc})")


def process_umask() -> int:
    """The process umask (read from /proc, where it can be read without changing it)."""
    try:
        with open("/proc/self/status") as fh:
            for line in fh:
                if line.startswith("Umask:"):
                    return int(line.split()[1], 8)
    except (OSError, ValueError, IndexError):
        pass
    with _held_guard:                  # os.umask can only be read by setting it
        mask = os.umask(0o022)
        os.umask(mask)
    return mask


def new_file_mode() -> int:
    """The mode a file created now gets: ``0666`` less the umask (what ``open`` gives)."""
    return 0o666 & ~process_umask()


@contextmanager
def atomic_path(path: str | os.PathLike) -> Iterator[Path]:
    """Yield a unique temporary name beside ``path``; rename it onto ``path`` on success.

    The file gets the mode of a newly created file (:func:`new_file_mode`: the umask
    applies; ``mkstemp``'s private 0600 would hide a lab's results from its group).  On
    any failure the temporary file is removed and ``path`` keeps its old content; an
    :class:`OSError` (disk full, permission) becomes a one-line :class:`InputError`.
    """
    path = Path(path)
    try:
        fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=_TMP_SUFFIX)
        os.close(fd)
    except OSError as exc:
        raise write_error(path, exc) from None
    tmp = Path(tmp)
    try:
        yield tmp
        with open(tmp, "rb+") as fh:      # the data is on disk before the name moves
            os.fsync(fh.fileno())
        os.chmod(tmp, new_file_mode())
        os.replace(tmp, path)
    except BaseException as exc:
        try:
            tmp.unlink()
        except OSError:
            pass
        if isinstance(exc, OSError):
            raise write_error(path, exc) from None
        raise


def write_bytes(path: str | os.PathLike, data: bytes) -> Path:
    """Write ``data`` to ``path`` atomically."""
    with atomic_path(path) as tmp:
        tmp.write_bytes(data)
    return Path(path)


def write_text(path: str | os.PathLike, text: str) -> Path:
    """Write UTF-8 ``text`` to ``path`` atomically."""
    return write_bytes(path, text.encode("utf-8"))


def write_parquet(data, path: str | os.PathLike, metadata: dict | None = None,
                  field_metadata: dict | None = None) -> Path:
    """Write a DataFrame (or an Arrow table) as Parquet atomically.

    ``metadata`` (str -> str) goes into the schema's key-value metadata next to pandas' own;
    ``field_metadata`` (column -> {str: str}) onto the columns.
    """
    table = data if isinstance(data, pa.Table) else pa.Table.from_pandas(data, preserve_index=False)
    if field_metadata:
        fields = [f.with_metadata({str(k): str(v) for k, v in field_metadata[f.name].items()})
                  if f.name in field_metadata else f for f in table.schema]
        table = pa.Table.from_arrays(table.columns,
                                     schema=pa.schema(fields, metadata=table.schema.metadata))
    if metadata:
        merged = dict(table.schema.metadata or {})
        merged.update({str(k).encode(): str(v).encode() for k, v in metadata.items()})
        table = table.replace_schema_metadata(merged)
    with atomic_path(path) as tmp:
        pq.write_table(table, tmp)
    return Path(path)


def write_csv(df, path: str | os.PathLike, **kwargs) -> Path:
    """``df.to_csv(path, index=False, **kwargs)`` atomically."""
    kwargs.setdefault("index", False)
    with atomic_path(path) as tmp:
        df.to_csv(tmp, **kwargs)
    return Path(path)


def save_figure(fig, path: str | os.PathLike, **kwargs) -> Path:
    """``fig.savefig`` atomically (format from the suffix of ``path``)."""
    path = Path(path)
    kwargs.setdefault("format", path.suffix.lstrip(".") or "png")
    with atomic_path(path) as tmp:
        fig.savefig(tmp, **kwargs)
    return path


# --- inputs ----------------------------------------------------------------------------

def file_sha256(path: str | os.PathLike) -> str:
    """SHA-256 of a file's content (hex)."""
    h = hashlib.sha256()
    try:
        with open(path, "rb") as fh:
            for block in iter(lambda: fh.read(1 << 20), b""):
                h.update(block)
    except OSError as exc:
        raise InputError(f"{describe_path(path)}: cannot read file ({exc.strerror or exc})") from None
    return h.hexdigest()


def read_input(path: str | os.PathLike, what: str) -> tuple[bytes, str]:
    """Read an input file once: ``(content, sha256 of the content)``.

    A workflow parses these bytes (:func:`parse_toml`) and records this hash, so a file
    edited while the work runs can neither mix two versions into the results nor be
    recorded under a hash it was not computed with.
    """
    path = Path(path)
    try:
        data = path.read_bytes()
    except FileNotFoundError:
        raise InputError(f"{path}: {what} not found") from None
    except IsADirectoryError:
        raise InputError(f"{path}: {what} is a folder, not a file") from None
    except PermissionError:
        raise InputError(f"{path}: {what} is not readable") from None
    except OSError as exc:
        raise InputError(f"{path}: cannot read {what} ({exc.strerror or exc})") from None
    return data, hashlib.sha256(data).hexdigest()


def parse_toml(data: bytes, path: str | os.PathLike, allowed: set[str] | None = None) -> dict:
    """Parse the bytes of a TOML file read by :func:`read_input` (every failure one line
    naming ``path``; ``allowed``: the top-level keys the file may have)."""
    path = Path(path)
    try:
        doc = tomllib.loads(data.decode("utf-8"))
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
        raise InputError(f"{path}: not valid TOML ({exc})") from None
    _check_keys(doc, path, allowed)
    return doc


def _check_keys(doc: dict, path: str | os.PathLike, allowed: set[str] | None) -> None:
    """One line naming the top-level keys of ``doc`` that ``allowed`` does not list."""
    if allowed is not None:
        unknown = set(doc) - set(allowed)
        if unknown:
            raise InputError(f"{Path(path).name}: unknown key(s) {', '.join(sorted(unknown))}")


#: Parsed TOML documents by (resolved path, size, modification time in ns): a study reads
#: the same packaged pump, preset and scenario files hundreds of times (about a fifth of a
#: small study's Python time went to parsing them again).  A file changed on disk has a new
#: key, so it is read again.
_TOML_CACHE: dict[tuple[str, int, int], dict] = {}
_TOML_CACHE_LOCK = threading.Lock()


def _tree_copy(value):
    """A copy of a parsed TOML document that shares only immutable leaves (tables and
    arrays are new), so a caller that edits its copy never edits the cache."""
    if isinstance(value, dict):
        return {k: _tree_copy(v) for k, v in value.items()}
    if isinstance(value, list):
        return [_tree_copy(v) for v in value]
    return value


def read_toml(path: str | os.PathLike, what: str, allowed: set[str] | None = None) -> dict:
    """Read a TOML file, turning every failure into a one-line :class:`InputError`.

    The parsed document is kept per file (:data:`_TOML_CACHE`, keyed on the file's size and
    modification time) and each call gets its own copy.

    Parameters
    ----------
    path : path-like
        The file.
    what : str
        What the file is, for the message (``"parameter file"``, ``"scenario file"`` ...).
    allowed : set of str, optional
        Top-level keys the file may have; others are reported by name.
    """
    try:
        st = os.stat(path)
        key = (os.path.realpath(path), st.st_size, st.st_mtime_ns)
    except OSError:
        key = None                       # read_input below gives the one-line error
    doc = _TOML_CACHE.get(key) if key is not None else None
    if doc is None:
        data, _ = read_input(path, what)
        doc = parse_toml(data, path, None)
        if key is not None:
            with _TOML_CACHE_LOCK:
                _TOML_CACHE[key] = doc
    _check_keys(doc, path, allowed)
    return _tree_copy(doc)


def check_out_file(path: str | os.PathLike, suffix: str, ours, what: str) -> Path:
    """Refuse, before any work, an output file a command could not write or would wrongly
    replace.

    Parameters
    ----------
    path : path-like
        The ``--out`` file.
    suffix : str
        The suffix its name must have (``".toml"``).
    ours : callable
        ``ours(path) -> bool``: True if an existing file at ``path`` was written by this
        command (only such a file may be replaced).
    what : str
        What the command writes, for the messages (``"calibrated preset"``).

    Raises
    ------
    InputError
        A name that is not valid UTF-8 or lacks ``suffix``, a folder, an existing file that
        is not ``ours``, or a folder that does not exist or cannot be written.
    """
    path = check_out_name(path)
    if path.suffix.lower() != suffix:
        raise InputError(f"out: must be a {suffix} file name (the {what}), got {str(path)!r}")
    if path.is_dir():
        raise InputError(f"out: {path} is a folder; give a {suffix} file name")
    if path.exists() and not ours(path):
        raise InputError(f"out: {path} exists and is not a {what} written by vadlab; choose "
                         "another file name")
    folder = path.parent if str(path.parent) else Path(".")
    if not folder.is_dir():
        raise InputError(f"out: folder {folder} does not exist")
    if not os.access(folder, os.W_OK | os.X_OK):
        raise InputError(f"out: cannot write in folder {folder} (permission denied)")
    return path


# --- size ------------------------------------------------------------------------------

def available_memory_bytes() -> int:
    """Memory this process could still allocate (MemAvailable, else total RAM)."""
    try:
        with open("/proc/meminfo") as fh:
            for line in fh:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except (OSError, ValueError, IndexError):
        pass
    try:
        return os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES")
    except (ValueError, OSError, AttributeError):  # pragma: no cover - not POSIX
        return 1 << 34


def format_bytes(n: float) -> str:
    """``n`` bytes as text (``1.2 GB``)."""
    for unit in ("B", "kB", "MB", "GB", "TB", "PB"):
        if abs(n) < 1000 or unit == "PB":
            return f"{n:.3g} {unit}" if unit != "B" else f"{int(n)} B"
        n /= 1000.0
    return f"{n:.3g} EB"  # pragma: no cover


def check_memory(needed_bytes: float, field: str, what: str, limit: float | None = None) -> None:
    """Refuse up front a run that needs more memory than the machine has.

    Parameters
    ----------
    needed_bytes : float
        Estimate of the memory the run needs.
    field : str
        The option that sets the size (named in the message).
    what : str
        What is being sized, e.g. ``"60000000000 samples x 40 channels"``.
    limit : float, optional
        Bytes allowed (default: the memory available now).
    """
    limit = available_memory_bytes() if limit is None else limit
    if not needed_bytes <= limit:
        raise InputError(f"{field}: needs about {format_bytes(needed_bytes)} of memory "
                         f"({what}), more than the {format_bytes(limit)} available")
