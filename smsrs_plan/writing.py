"""Outputs written all or nothing: one file (:func:`write_atomic`), or a whole folder
(:func:`check_output_dir` first, then :func:`write_folder` or :func:`staged_files`): written
complete under a temporary name beside the target, synced, and swapped in by one rename, so a
reader, a crash or Ctrl-C never sees half of it. Names never become paths
(:func:`name_as_file_part`). :class:`OutputError` is the one error (the command line exits 4).
"""

from __future__ import annotations

import contextlib
import ctypes
import errno
import os
import shutil
import tempfile
from collections.abc import Iterator
from pathlib import Path

from . import interrupts
from .model.files import printable


class OutputError(RuntimeError):
    """An output that cannot be written where it was asked for (the command line exits 4).

    ``str(err)`` is a single line: ``<path>: <why>``.
    """

    def __init__(self, path: str | os.PathLike, problem: str):
        self.path = str(path)
        self.problem = problem
        super().__init__(printable(f"{self.path}: {problem}"))


FILE_PART_MAX_BYTES = 100  # a name's part of a file or folder name (two fit in NAME_MAX, 255)


def name_as_file_part(name: str, max_bytes: int = FILE_PART_MAX_BYTES) -> str:
    """``name`` (a case's, a state's, a plan's start or goal) made safe as part of one file or
    folder name: it never becomes a path. Letters and digits of any script and ``-_.+`` are
    kept; every other character (``/``, ``\\``, spaces, control characters) becomes ``_``, and so
    does a leading dot (no hidden name, no ``.`` or ``..``); cut to ``max_bytes`` bytes of UTF-8
    (at a character boundary). Never empty."""
    text = "".join(c if (c.isalnum() or c in "-_.+") else "_" for c in str(name))
    if text.startswith("."):
        text = "_" + text[1:]
    encoded = text.encode("utf-8", "surrogateescape")
    if len(encoded) > max_bytes:
        text = encoded[:max_bytes].decode("utf-8", "ignore")
    return text or "_"


def write_atomic(path: str | os.PathLike, data: str | bytes) -> None:
    """Write ``data`` to ``path`` through a temporary file in the same folder, then rename.

    A reader never sees a half-written file, and a failure leaves any old file untouched.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    # text as UTF-8 bytes: what text mode wrote on POSIX ("\n" stays "\n"), on every system
    payload = data.encode("utf-8") if isinstance(data, str) else data
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "wb") as fh:
            fh.write(payload)
            fh.flush()
            os.fsync(fh.fileno())
        umask = os.umask(0o022)
        os.umask(umask)
        os.chmod(tmp, 0o666 & ~umask)  # mkstemp makes the file private; an output is not
        interrupts.check()  # after Ctrl-C nothing is put in place, even if a library swallowed it
        os.replace(tmp, path)
    except BaseException:
        try:
            os.unlink(tmp)
        except FileNotFoundError:
            pass
        raise


# --- output folders ---------------------------------------------------------------------------
# A folder of outputs (a plan) is written complete under a temporary sibling name
# ``.<name>.smsrs-tmp-<pid>-<random>`` and then put in place by one rename: a new folder by
# rename(2), an existing one by renameat2(RENAME_EXCHANGE), which swaps the two names atomically
# (the old folder, now under the temporary name, is removed afterwards). A kill at any moment
# leaves the old complete folder or the new complete one under ``<name>``; a temporary folder
# left by a killed run (its pid is gone) is removed by the next run into the same place.
_TMP_TAG = ".smsrs-tmp-"
_RENAME_EXCHANGE = 2
_AT_FDCWD = -100


def _tmp_prefix(name: str) -> str:
    return f".{name[:64]}{_TMP_TAG}{os.getpid()}-"


def _oserror_text(err: OSError) -> str:
    return err.strerror or str(err)


def _check_replaceable(out: Path, replaceable: tuple[str, ...] | None) -> None:
    """An existing ``out`` may be replaced only when it is empty or holds nothing but
    ``replaceable`` files (a previous plan): never a folder of other things."""
    if replaceable is None:
        return
    for entry in os.scandir(out):
        if entry.name not in replaceable:
            raise OutputError(
                out,
                f"exists and holds {entry.name!r}, which is not an output of this "
                "command: refusing to replace the folder (choose another --out)",
            )
        if not entry.is_file(follow_symlinks=False):
            raise OutputError(
                out / entry.name,
                "is not a regular file: refusing to replace the folder (choose another --out)",
            )


def _LINK_TEXT(out: Path) -> str:  # noqa: N802 (a message, used twice)
    if not out.exists():
        return "is a symbolic link to nothing (a dangling link)"
    return (
        "is a symbolic link: the folder is put in place under that name, which a link "
        f"cannot take (give the folder itself, {printable(os.path.realpath(out))})"
    )


def _check_folder_name(out: Path) -> None:
    """OutputError unless ``out`` names a folder of its own: ``.``, ``..`` and ``/`` do not
    (the folder is written under a temporary name and renamed to ``out``)."""
    if out.name in ("", ".", ".."):
        raise OutputError(
            out,
            "names no folder of its own (., .. or /): give the name of the folder to write, "
            "such as out/plan",
        )


def check_output_dir(out: str | os.PathLike, *, replaceable: tuple[str, ...] | None = None) -> Path:
    """Fail fast with OutputError when ``out`` cannot become (or be replaced by) a folder of
    outputs: a file or a dangling link in the way, a name too long, no permission to create
    a folder next to it, a read-only file system. Writes nothing (a probe folder is made and
    removed). ``replaceable`` given: ``out`` is a folder :func:`write_folder` puts in place
    whole (see there), so it must also name a folder of its own (not ``.``, ``..``, ``/``)
    and not be a symbolic link, as the final rename requires; without it, files are written
    into ``out`` one by one (a link to a folder, or ``.``, is fine)."""
    out = Path(out)
    whole = replaceable is not None  # put in place as a whole by write_folder (a rename)
    if whole:
        _check_folder_name(out)
    try:
        if out.is_symlink() and (whole or not out.exists()):
            raise OutputError(out, _LINK_TEXT(out))
        if out.exists():
            if not out.is_dir():
                raise OutputError(out, "exists and is not a folder")
            _check_replaceable(out, replaceable)
        parent = Path(os.path.abspath(out)).parent
        while not os.path.lexists(parent):
            parent = parent.parent
        if not parent.is_dir():
            raise OutputError(out, f"{parent} is in the way and is not a folder")
        for part in Path(os.path.abspath(out)).parts:
            if len(os.fsencode(part)) > os.pathconf(parent, "PC_NAME_MAX"):
                raise OutputError(
                    out, f"the name {part[:40]}... is longer than the file system allows"
                )
        probe = tempfile.mkdtemp(prefix=_tmp_prefix(out.name) + "probe-", dir=parent)
        os.rmdir(probe)
    except OSError as err:
        raise OutputError(out, f"cannot be written ({_oserror_text(err)})") from None
    return out


def process_alive(pid: int) -> bool:
    """Whether process ``pid`` still runs (another user's counts as running)."""
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # another user's process
        return True
    return True


def _remove_stale(parent: Path, name: str) -> None:
    """Remove temporary folders of ``name`` left in ``parent`` by runs that were killed."""
    head = f".{name[:64]}{_TMP_TAG}"
    for entry in os.scandir(parent):
        if entry.name.startswith(head):
            pid = entry.name[len(head) :].split("-", 1)[0]
            if pid.isdigit() and not process_alive(int(pid)):
                shutil.rmtree(entry.path, ignore_errors=True)


def _exchange(a: Path, b: Path) -> bool:
    """Swap the names ``a`` and ``b`` atomically (Linux renameat2); False where unsupported."""
    try:
        renameat2 = ctypes.CDLL(None, use_errno=True).renameat2
    except (OSError, AttributeError):
        return False
    if renameat2(_AT_FDCWD, os.fsencode(a), _AT_FDCWD, os.fsencode(b), _RENAME_EXCHANGE) == 0:
        return True
    code = ctypes.get_errno()
    if code in (errno.EINVAL, errno.ENOSYS, errno.EOPNOTSUPP):
        return False
    raise OSError(code, os.strerror(code), str(b))


def _fsync_dir(path: Path) -> None:
    try:
        fd = os.open(path, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


def write_folder(
    out: str | os.PathLike,
    files: dict[str, str | bytes],
    *,
    replaceable: tuple[str, ...] | None = None,
) -> Path:
    """Put the folder ``out`` holding exactly ``files`` (name → content) in place, all or nothing.

    The folder is written complete under a temporary sibling name, then renamed into place; an
    existing ``out`` is swapped atomically with it and then removed (so a kill leaves the old or
    the new complete folder, never a mix) -- only when it is empty or holds nothing but
    ``replaceable`` files. Two runs racing into one place: each puts a complete folder in place,
    the last to finish wins. Errors: OutputError (one line: which path, why); nothing is left.
    """
    out = Path(out)
    _check_folder_name(out)
    made = _missing_folders(Path(os.path.abspath(out)).parent)  # removed again on failure
    try:
        if out.is_symlink():
            raise OutputError(out, _LINK_TEXT(out))
        if out.exists() and not out.is_dir():
            raise OutputError(out, "exists and is not a folder")
        tmp = _new_stage(out.parent, out.name)
    except OSError as err:
        raise OutputError(out, f"cannot be written ({_oserror_text(err)})") from None
    try:
        umask = os.umask(0o022)
        os.umask(umask)
        os.chmod(tmp, 0o777 & ~umask)  # mkdtemp makes it private; the folder is an output
        for name, data in files.items():
            write_atomic(tmp / name, data)
        _fsync_dir(tmp)
        interrupts.check()  # after Ctrl-C nothing is put in place, even if a library swallowed it
        while True:
            try:
                os.rename(tmp, out)  # out absent (or an empty folder): atomic
                break
            except OSError as err:
                if err.errno not in (errno.EEXIST, errno.ENOTEMPTY):
                    raise
            _check_replaceable(out, replaceable)
            if _exchange(tmp, out):
                break  # tmp now holds the old folder
            # no atomic exchange on this file system: two renames (a short window without out)
            old = Path(tempfile.mkdtemp(prefix=_tmp_prefix(out.name) + "old-", dir=out.parent))
            os.rename(out, old / "previous")
            os.rename(tmp, out)
            os.rename(old, tmp)
            break
        _fsync_dir(out.parent)
    except OSError as err:
        shutil.rmtree(tmp, ignore_errors=True)
        _remove_empty(made)
        raise OutputError(out, f"cannot be written ({_oserror_text(err)})") from None
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        _remove_empty(made)
        raise
    shutil.rmtree(tmp, ignore_errors=True)
    return out


def _new_stage(parent: Path, name: str) -> Path:
    """An empty temporary folder in ``parent`` for the output ``name`` (``parent`` made if need
    be, the stale stages of interrupted runs removed first), where outputs are written before
    they are put in place."""
    parent.mkdir(parents=True, exist_ok=True)
    _remove_stale(parent, name)
    return Path(tempfile.mkdtemp(prefix=_tmp_prefix(name), dir=parent))


def _missing_folders(folder: Path) -> list[Path]:
    """``folder`` and those above it that do not exist yet, innermost first."""
    missing = []
    for f in (folder, *folder.parents):
        if os.path.lexists(f):
            break
        missing.append(f)
    return missing


def _remove_empty(folders: list[Path]) -> None:
    """Remove ``folders`` (innermost first) that are still empty: what a failed write made."""
    for f in folders:
        with contextlib.suppress(OSError):
            f.rmdir()


@contextlib.contextmanager
def staged_files(out: str | os.PathLike) -> Iterator[Path]:
    """Write a set of output files into the folder ``out``, all of them or none: the block
    writes them into the folder it is given (a temporary sibling of ``out``); when it ends
    without an error and no interrupt is pending, each file is renamed into ``out`` (created
    if need be; files of other names there are left alone, same-named ones replaced), with
    SIGINT deferred over those renames. On an error or an interrupt nothing reaches ``out``.
    Errors: OutputError (one line)."""
    out = Path(out)
    parent = Path(os.path.abspath(out)).parent
    made = _missing_folders(parent)  # made for the stage: removed again unless committed
    committed = False
    try:
        stage = _new_stage(parent, out.name)
    except OSError as err:
        raise OutputError(out, f"cannot be written ({_oserror_text(err)})") from None
    try:
        yield stage
        interrupts.check()
        with interrupts.deferred():
            out.mkdir(parents=True, exist_ok=True)
            for entry in sorted(os.scandir(stage), key=lambda e: e.name):
                os.replace(entry.path, out / entry.name)
            committed = True
            _fsync_dir(out)
    except OSError as err:
        raise OutputError(
            err.filename or out, f"cannot be written ({_oserror_text(err)})"
        ) from None
    finally:
        shutil.rmtree(stage, ignore_errors=True)
        if not committed:
            _remove_empty(made)
