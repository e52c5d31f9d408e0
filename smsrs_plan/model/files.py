"""Reading people's files (TOML/JSON), finding bundled ones, checking fields, writing atomically.

Every problem with a file a person wrote is raised as :class:`InputError`, which names the file,
the field and what is wrong in one line; the command line prints that line and exits with code 2.
"""

from __future__ import annotations

import json
import math
import os
import tempfile
import tomllib
from pathlib import Path
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    import numpy as np

__all__ = ["InputError", "OutputError", "read_document", "Fields", "write_atomic", "bundled_dir", "bundled_names",
           "resolve_file", "document_kind", "expect_kind", "KINDS"]

KINDS = ("case", "state", "chain", "plan")
_KIND_TEXT = {"case": "a case file (targets)", "state": "a state file (joint angles q_deg)",
              "chain": "a chain file (modules, side_a, side_b)",
              "plan": "the plan.json of a plan (smsrs-plan plan)"}
_KIND_USE = {"case": "a case is the task of `smsrs-plan ik` or the --to of `smsrs-plan plan`",
             "state": "a state is the --from or --to of `smsrs-plan plan`",
             "chain": "a chain goes to --chain",
             "plan": "a plan.json is the --from of the next `smsrs-plan plan`"}


class InputError(ValueError):
    """A file (or a command-line value) that cannot be used as given.

    ``str(err)`` is a single line: ``<file>: <field>: <what is wrong>``.
    """

    def __init__(self, source: str | os.PathLike, field: str | None, problem: str):
        self.source = str(source)
        self.field = field
        self.problem = problem
        where = f"{self.source}: {field}" if field else self.source
        super().__init__(f"{where}: {problem}")


class OutputError(RuntimeError):
    """An output that cannot be written where it was asked for (the command line exits 4).

    ``str(err)`` is a single line: ``<path>: <why>``.
    """

    def __init__(self, path: str | os.PathLike, problem: str):
        self.path = str(path)
        self.problem = problem
        super().__init__(f"{self.path}: {problem}")


def read_document(path: str | os.PathLike) -> dict[str, Any]:
    """Parse a TOML file (or JSON, by the ``.json`` suffix) into a dict; errors become InputError."""
    path = Path(path)
    try:
        raw = path.read_bytes()
    except FileNotFoundError:
        raise InputError(path, None, "no such file") from None
    except OSError as err:
        raise InputError(path, None, f"cannot be read ({err.strerror})") from None
    try:
        text = raw.decode("utf-8")
        if path.suffix.lower() == ".json":
            data = json.loads(text)
        else:
            data = tomllib.loads(text)
    except UnicodeDecodeError:
        raise InputError(path, None, "is not UTF-8 text") from None
    except (tomllib.TOMLDecodeError, json.JSONDecodeError) as err:
        kind = "JSON" if path.suffix.lower() == ".json" else "TOML"
        raise InputError(path, None, f"is not valid {kind} ({err})") from None
    if not isinstance(data, dict):
        raise InputError(path, None, "must hold a table of fields at the top level")
    return data


_REQUIRED = object()


class Fields:
    """Typed access to the fields of one table of a document, with errors that name the field.

    ``prefix`` is the dotted path of the table inside the file (``"targets[2]"``), used in messages.
    """

    def __init__(self, source: str | os.PathLike, table: dict[str, Any], prefix: str = ""):
        self.source = str(source)
        self.table = table
        self.prefix = prefix

    def name(self, key: str) -> str:
        return f"{self.prefix}.{key}" if self.prefix else key

    def error(self, key: str | None, problem: str) -> InputError:
        return InputError(self.source, self.name(key) if key else (self.prefix or None), problem)

    def has(self, key: str) -> bool:
        return key in self.table

    def _get(self, key: str, default: Any) -> Any:
        if key in self.table:
            return self.table[key]
        if default is _REQUIRED:
            raise self.error(key, "is missing")
        return default

    def string(self, key: str, default: Any = _REQUIRED, *,
               choices: tuple[str, ...] | None = None) -> str:
        value = self._get(key, default)
        if not isinstance(value, str) or not value:
            raise self.error(key, f"must be a non-empty string, not {value!r}")
        if choices is not None and value not in choices:
            raise self.error(key, f"must be one of {', '.join(choices)}, not {value!r}")
        return value

    def boolean(self, key: str, default: bool) -> bool:
        value = self._get(key, default)
        if not isinstance(value, bool):
            raise self.error(key, f"must be true or false, not {value!r}")
        return value

    def integer(self, key: str, *, minimum: int | None = None) -> int:
        value = self._get(key, _REQUIRED)
        if isinstance(value, bool) or not isinstance(value, int):
            raise self.error(key, f"must be a whole number, not {value!r}")
        if minimum is not None and value < minimum:
            raise self.error(key, f"must be at least {minimum}, not {value}")
        return value

    def number(self, key: str, default: Any = _REQUIRED, *,
               positive: bool = False, nonnegative: bool = False) -> float:
        value = self._get(key, default)
        return self._check_number(key, value, positive=positive, nonnegative=nonnegative)

    def _check_number(self, key: str, value: Any, *, positive: bool = False,
                      nonnegative: bool = False) -> float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise self.error(key, f"must be a number, not {value!r}")
        value = float(value)
        if not math.isfinite(value):
            raise self.error(key, f"must be finite, not {value}")
        if positive and value <= 0:
            raise self.error(key, f"must be positive, not {value}")
        if nonnegative and value < 0:
            raise self.error(key, f"must not be negative, not {value}")
        return value

    def array(self, key: str, shape: tuple[int, ...]) -> np.ndarray:
        """A nested list of finite numbers of exactly ``shape``."""
        import numpy as np  # here, not at import: the command line's --help needs no numpy

        value = self._get(key, _REQUIRED)
        try:
            arr = np.array(value, dtype=object)
        except ValueError:
            arr = None
        if arr is None or arr.shape != shape:
            dims = " x ".join(str(n) for n in shape)
            raise self.error(key, f"must be a {dims} array of numbers, not {_describe_value(value)}")
        flat = [self._check_number(key, v) for v in arr.ravel()]
        return np.array(flat, dtype=float).reshape(shape)

    def tables(self, key: str) -> list["Fields"]:
        """An array of tables (``[[key]]`` in TOML), each wrapped as Fields."""
        value = self._get(key, _REQUIRED)
        if not isinstance(value, list) or not value or not all(isinstance(t, dict) for t in value):
            raise self.error(key, "must be a non-empty array of tables")
        return [Fields(self.source, t, f"{self.name(key)}[{i}]") for i, t in enumerate(value)]

    def reject_unknown(self, known: set[str]) -> None:
        """Unknown keys are usually typos: name the first one."""
        for key in self.table:
            if key not in known:
                raise self.error(key, f"is not a known field (known: {', '.join(sorted(known))})")


def _describe_value(value: Any) -> str:
    """What a value that should have been an array is, for an error message."""
    import numpy as np  # as in Fields.array: --help needs no numpy

    if isinstance(value, (list, tuple)):
        try:
            arr = np.array(value, dtype=object)
        except ValueError:
            arr = None
        if arr is not None and arr.ndim == 1:
            return f"a list of {len(value)} value{'s' if len(value) != 1 else ''}"
        if arr is not None:
            return "a " + " x ".join(str(n) for n in arr.shape) + " array"
        return f"a list of {len(value)} rows of different lengths"
    return f"{type(value).__name__} {value!r}"[:80]


def document_kind(doc: dict[str, Any]) -> str | None:
    """Which of :data:`KINDS` a document is, by its fields (None: none of them)."""
    if "targets" in doc:
        return "case"
    if "q_deg" in doc:
        return "state"
    if "modules" in doc or "side_a" in doc or "side_b" in doc:
        return "chain"
    if isinstance(doc.get("goal"), dict) and "joint_names" in doc:
        return "plan"
    return None


def expect_kind(path: str | os.PathLike, doc: dict[str, Any], kind: str) -> None:
    """InputError (one line) when ``doc`` is plainly another kind of file than ``kind``."""
    found = document_kind(doc)
    if found is not None and found != kind:
        raise InputError(path, None, f"is {_KIND_TEXT[found]}, not {_KIND_TEXT[kind]}: "
                                     f"{_KIND_USE[found]}")


def write_atomic(path: str | os.PathLike, data: str | bytes) -> None:
    """Write ``data`` to ``path`` through a temporary file in the same folder, then rename.

    A reader never sees a half-written file, and a failure leaves any old file untouched.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    mode = "wb" if isinstance(data, bytes) else "w"
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, mode, **({} if mode == "wb" else {"encoding": "utf-8"})) as fh:
            fh.write(data)
            fh.flush()
            os.fsync(fh.fileno())
        umask = os.umask(0o022)
        os.umask(umask)
        os.chmod(tmp, 0o666 & ~umask)  # mkstemp makes the file private; an output is not
        os.replace(tmp, path)
    except BaseException:
        try:
            os.unlink(tmp)
        except FileNotFoundError:
            pass
        raise

def bundled_dir() -> Path:
    """The folder of bundled TOML files: inside the installed package, or the source tree's ``cases/``."""
    here = Path(__file__).resolve().parent.parent  # the smsrs_plan package
    for folder in (here / "cases", here.parent / "cases"):
        if folder.is_dir():
            return folder
    raise RuntimeError("the bundled cases folder is missing from this installation")


def bundled_names(kind: str | None = None) -> list[str]:
    """The bundled files' names, all of them or those of one of :data:`KINDS`."""
    paths = sorted(bundled_dir().glob("*.toml"))
    if kind is None:
        return [p.stem for p in paths]
    out = []
    for p in paths:
        try:
            if document_kind(read_document(p)) == kind:
                out.append(p.stem)
        except InputError:
            continue
    return out


def _bundled_text(what: str) -> str:
    """``bundled cases: case1, ...; states: current`` for the kinds ``what`` names."""
    kinds = [k for k in ("state", "case", "chain") if k in what] or [None]
    parts = []
    for kind in kinds:
        names = bundled_names(kind)
        label = "bundled" if kind is None else f"{kind}s"
        parts.append(f"{label}: {', '.join(names) or 'none'}")
    text = "; ".join(parts)
    return text if kinds == [None] else "bundled " + text


def resolve_file(name_or_path: str | os.PathLike, *, what: str, relative_to: Path | None = None) -> Path:
    """Turn ``case1`` / ``smsrs9`` / ``path/to/file.toml`` into an existing file.

    A value that names an existing file (relative to ``relative_to`` when given, else to the
    working directory) is that file; otherwise a bare name is looked up among the bundled files.
    """
    text = str(name_or_path)
    candidates = [Path(text)]
    if relative_to is not None and not Path(text).is_absolute():
        candidates.insert(0, relative_to / text)
    for cand in candidates:
        if cand.is_file():
            return cand
    if os.sep not in text and "/" not in text:
        stem = text[:-5] if text.endswith(".toml") else text
        bundled = bundled_dir() / f"{stem}.toml"
        if bundled.is_file():
            return bundled
    raise InputError(text, None, f"no such {what} file, and not a bundled name ({_bundled_text(what)})")
