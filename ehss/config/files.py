"""Reading the files a user hands in, bounded, and writing output files whole.

Reads (:func:`read_bytes`, :func:`read_text`, :func:`read_json`): the path is checked with
``stat`` before it is opened, so a FIFO (which would block the open), a device (``/dev/zero``
never ends), a folder or a socket is refused unread; a regular file bigger than the caller's
limit is refused by its size, and the read stops at the limit if the file grows meanwhile. A
file is opened non-blocking and checked again on its descriptor, so one swapped for a FIFO
after the check cannot hang the read either. JSON is parsed with deep nesting and oversized
integers refused as not JSON (Python's parser would raise RecursionError or ValueError).

An output file a command will write is checked first with :func:`check_new_file`, which creates
nothing (not even its folder) and refuses an existing file unless the user gave ``--force``;
:func:`make_folder` creates the folder once the inputs are checked and the output is made;
:func:`removed_if_left_empty` removes the folders a failed command made and wrote nothing into.

Writes (:func:`write_bytes`, :func:`write_text`, :func:`replaced`): the content goes to a hidden
temporary file beside the target (``.NAME.<random>.tmp``), is flushed to the disk, and only
then renamed over the target: a reader sees the old file or the new one, never half of one. A
failed write (a full disk, an I/O error, a folder where the file goes) removes the temporary
file and is an :class:`~ehss.config.errors.IOFailure` naming the file (exit code 1).

The limits of the files ehss reads are the ``*_BYTES_MAX`` constants below (docs/limits.md
lists them with what they bound): a read takes about its limit in memory, the parse of a CSV or
JSON file several times that.
"""

from __future__ import annotations

import contextlib
import errno
import json
import os
import stat
import tempfile
from pathlib import Path
from typing import Any, Iterable, Iterator, Sequence

from .errors import EhssError, InputFileError, IOFailure

KIB, MIB = 1 << 10, 1 << 20
CONFIG_BYTES_MAX = 1 * MIB          # a bench config (TOML) is a few KiB
SCENARIO_BYTES_MAX = 1 * MIB        # a scenario (TOML) is under 1 KiB
DBC_BYTES_MAX = 4 * MIB             # the DBC of a run is some 10 KiB
JSON_BYTES_MAX = 64 * MIB           # provenance, summaries, size reports, manifests, sweep.json
FLOW_TABLE_BYTES_MAX = 64 * MIB     # a flow test's CSV: 10^6 points of up to 67 bytes a row
RUN_RECORD_BYTES_MAX = 256 * MIB   # a run.csv or CAN log identify --run reads: 1000 s ~140 MB
PLOT_BYTES_MAX = 64 * MIB           # a PNG a report embeds (ehss's plots are ~100 KiB)
GENERATED_BYTES_MAX = 16 * MIB      # a generated file read back (the C of a config: ~50 KiB)

_KINDS = ((stat.S_ISDIR, "a folder"), (stat.S_ISFIFO, "a FIFO"),
          (stat.S_ISCHR, "a character device"), (stat.S_ISBLK, "a block device"),
          (stat.S_ISSOCK, "a socket"))


def size_text(n: int) -> str:
    """A byte count for people: 1 MiB, 64 KiB, 1000 bytes."""
    for unit, size in (("GiB", 1 << 30), ("MiB", MIB), ("KiB", KIB)):
        if n >= size and n % size == 0:
            return f"{n // size} {unit}"
    return f"{n} bytes"


def _kind(mode: int) -> str | None:
    """What a file that is not regular is ("a FIFO", ...); None for a regular file."""
    if stat.S_ISREG(mode):
        return None
    return next((name for test, name in _KINDS if test(mode)), "not a regular file")


def _refuse(path: Path, detail: str) -> InputFileError:
    return InputFileError(str(path), detail)


def regular_file(path: str | Path, limit: int) -> os.stat_result:
    """``path``'s status, once it is a regular file (symbolic links followed) of at most
    ``limit`` bytes; an :class:`InputFileError` otherwise. Nothing is opened."""
    p = Path(path)
    try:
        st = os.stat(p)
    except FileNotFoundError:
        raise _refuse(p, "no such file") from None
    except OSError as e:
        raise _refuse(p, f"cannot read: {e.strerror or e}") from None
    kind = _kind(st.st_mode)
    if kind is not None:
        raise _refuse(p, f"is {kind}; allowed: a regular file")
    if st.st_size > limit:
        raise _refuse(p, f"{st.st_size} bytes; allowed: at most {size_text(limit)}")
    return st


def read_bytes(path: str | Path, limit: int) -> bytes:
    """The contents of the regular file ``path`` of at most ``limit`` bytes (see the module
    docstring); an :class:`InputFileError` for anything else, an :class:`IOFailure` for a read
    the system failed."""
    p = Path(path)
    regular_file(p, limit)
    try:
        fd = os.open(p, os.O_RDONLY | os.O_NONBLOCK | os.O_NOCTTY | getattr(os, "O_CLOEXEC", 0))
    except OSError as e:
        raise _refuse(p, f"cannot read: {e.strerror or e}") from None
    try:
        kind = _kind(os.fstat(fd).st_mode)
        if kind is not None:
            raise _refuse(p, f"is {kind}; allowed: a regular file")
        chunks, total = [], 0
        while total <= limit:
            block = os.read(fd, min(MIB, limit + 1 - total))
            if not block:
                break
            chunks.append(block)
            total += len(block)
    except OSError as e:
        raise IOFailure(f"{p}: cannot read: {e.strerror or e}") from None
    finally:
        os.close(fd)
    if total > limit:
        raise _refuse(p, f"more than {size_text(limit)}; allowed: at most {size_text(limit)}")
    return b"".join(chunks)


def read_text(path: str | Path, limit: int) -> str:
    """:func:`read_bytes` decoded as UTF-8 (a byte-order mark dropped)."""
    raw = read_bytes(path, limit)
    try:
        return raw.decode("utf-8-sig")
    except UnicodeDecodeError as e:
        raise _refuse(Path(path), f"not UTF-8 text ({e.reason} at byte {e.start})") from None


def parse_json(text: str, where: str) -> Any:
    """JSON text parsed; deep nesting, an integer beyond Python's digit limit and bad syntax are
    an :class:`InputFileError` for ``where``."""
    try:
        return json.loads(text)
    except RecursionError:
        raise InputFileError(where, "not JSON ehss wrote: nested too deeply") from None
    except ValueError as e:    # JSONDecodeError, or an integer of too many digits
        detail = "an integer of too many digits" if "digits" in str(e) else str(e)
        raise InputFileError(where, f"not readable JSON: {detail[:200]}") from None


def read_json(path: str | Path, limit: int = JSON_BYTES_MAX) -> Any:
    """A JSON file read with :func:`read_text` and parsed with :func:`parse_json`."""
    return parse_json(read_text(path, limit), str(path))


def _existing_ancestor(p: Path) -> Path:
    p = p.absolute()
    while not p.exists() and p != p.parent:
        p = p.parent
    return p


def _check_writable(folder: Path, option: str, target: Path) -> None:
    """The nearest existing folder of ``folder`` takes a new folder (one is made there and
    removed at once: permissions alone do not say it, as in /proc)."""
    base = _existing_ancestor(folder)
    try:
        if not base.is_dir():
            raise NotADirectoryError(errno.ENOTDIR, "not a folder")
        os.rmdir(tempfile.mkdtemp(prefix=".ehss-probe-", dir=base))
    except OSError as e:
        raise EhssError(f"{option} {target}: cannot write there: {base}: "
                        f"{e.strerror or e}") from None


def check_new_file(path: str | Path, *, force: bool, option: str = "-o") -> Path:
    """``path`` once a file could be written there: not a folder, not an existing file unless
    ``force`` (the user's ``--force``), and its nearest existing folder writable. Nothing is
    created; a refusal is an :class:`~ehss.config.errors.EhssError` naming ``option``."""
    p = Path(path)
    if p.is_dir():
        raise EhssError(f"{option} {p}: is a folder; allowed: the file to write")
    if (p.exists() or p.is_symlink()) and not force:
        raise EhssError(f"{option} {p}: exists; allowed: another file, or --force to replace it")
    _check_writable(p.parent, option, p)
    return p


def check_out_folder(folder: str | Path, names: Iterable[str], *, force: bool,
                     option: str = "-o") -> Path:
    """``folder`` once a command's files (``names``) could be written into it: not a file, its
    nearest existing folder writable, and, unless ``force`` (the user's ``--force``), none of
    ``names`` already there, except in an earlier output folder of ehss (one that holds the
    ``provenance.json`` ehss writes beside its outputs: its files are replaced). Nothing is
    created; a refusal is an :class:`~ehss.config.errors.EhssError` naming ``option``."""
    p = Path(folder)
    if p.exists() and not p.is_dir():
        raise EhssError(f"{option} {p}: exists and is not a folder; allowed: a folder")
    _check_writable(p, option, p)
    if p.is_dir() and not force and not (p / "provenance.json").is_file():
        taken = sorted(n for n in set(names) if (p / n).exists() or (p / n).is_symlink())
        if taken:
            raise EhssError(f"{option} {p}: holds {', '.join(taken[:4])}"
                            f"{' ...' if len(taken) > 4 else ''} and is no output folder of "
                            "ehss (no provenance.json); allowed: a new or empty folder, an "
                            "earlier output folder of ehss, or --force to replace them")
    return p


def make_folder(folder: str | Path) -> Path:
    """``folder`` and its parents, created if missing; an :class:`IOFailure` naming it when the
    system refuses."""
    p = Path(folder)
    try:
        p.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        raise IOFailure(f"{p}: cannot create the folder: {e.strerror or e}") from None
    return p


@contextlib.contextmanager
def removed_if_left_empty(folder: str | Path, subfolders: Iterable[str] = ()) -> Iterator[Path]:
    """A block that may make ``folder`` (with its missing parents) and its ``subfolders``:
    when the block fails, each of them it made that is still empty is removed again (the
    deepest first), so that a command that could write nothing (a full disk) leaves no empty
    folder behind. Folders that were there before, and folders that hold anything, stay."""
    top = Path(folder).absolute()
    made = [top / name for name in subfolders if not os.path.lexists(top / name)]
    p = top
    while not os.path.lexists(p) and p != p.parent:
        made.append(p)
        p = p.parent
    try:
        yield Path(folder)
    except BaseException:
        for d in made:
            with contextlib.suppress(OSError):      # not empty, or not made: kept
                d.rmdir()
        raise


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def _write_failure(path: Path, e: OSError) -> IOFailure:
    if isinstance(e, IsADirectoryError) or path.is_dir():
        return IOFailure(f"{path}: cannot write: a folder is in the way")
    return IOFailure(f"{path}: cannot write: {e.strerror or e}")


@contextlib.contextmanager
def replaced(path: str | Path) -> Iterator[Path]:
    """A temporary path beside ``path`` for a writer that wants a file name (pyarrow, a
    plotting library); once the block wrote it, it is flushed and renamed over ``path``. A
    failure removes it and raises :class:`IOFailure` naming ``path``."""
    p = Path(path)
    try:
        fd, tmp_name = tempfile.mkstemp(prefix=f".{p.name}.", suffix=".tmp", dir=p.parent)
        os.close(fd)
    except OSError as e:
        raise _write_failure(p, e) from None
    tmp = Path(tmp_name)
    try:
        yield tmp
        with open(tmp, "rb+") as f:
            os.fsync(f.fileno())
        os.chmod(tmp, 0o666 & ~_umask())      # mkstemp makes it 0600
        os.replace(tmp, p)
    except OSError as e:
        raise _write_failure(p, e) from None
    finally:
        tmp.unlink(missing_ok=True)


@contextlib.contextmanager
def replaced_together(paths: Sequence[Path]) -> Iterator[dict[Path, Path]]:
    """:func:`replaced` for a set of files that belong together (a fitted config, its record
    and its plots): the block gets a temporary path for each and writes them all (each write in
    :func:`naming`); only then is each renamed over its target. A failed write renames none of
    them: the previous files stay as they were."""
    with contextlib.ExitStack() as stack:
        yield {p: stack.enter_context(replaced(p)) for p in paths}


@contextlib.contextmanager
def naming(path: str | Path) -> Iterator[None]:
    """A write to a temporary file of ``path`` whose failure is an :class:`IOFailure` naming
    ``path``."""
    try:
        yield
    except OSError as e:
        raise _write_failure(Path(path), e) from None


def write_bytes(path: str | Path, data: bytes) -> Path:
    """Write ``data`` to ``path`` whole (see the module docstring)."""
    p = Path(path)
    with replaced(p) as tmp:
        try:
            with open(tmp, "wb") as f:
                f.write(data)
        except OSError as e:
            raise _write_failure(p, e) from None
    return p


def write_text(path: str | Path, text: str) -> Path:
    """Write ``text`` to ``path`` as UTF-8 with ``\\n`` line ends, whole."""
    return write_bytes(path, text.encode("utf-8"))
