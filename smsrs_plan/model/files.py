"""Reading people's files (TOML/JSON), finding bundled ones, checking fields (outputs are
:mod:`smsrs_plan.writing`'s).

Every problem with a file a person wrote is raised as :class:`InputError`, which names the file,
the field and what is wrong in one line; the command line prints that line and exits with code 2.
"""

from __future__ import annotations

import json
import math
import os
import stat
import tomllib
from pathlib import Path
from typing import TYPE_CHECKING, Any

from . import bounds

if TYPE_CHECKING:
    import numpy as np

__all__ = [
    "InputError",
    "read_document",
    "read_bytes",
    "Fields",
    "bundled_dir",
    "bundled_names",
    "resolve_file",
    "is_bundled_name",
    "printable",
    "document_kind",
    "expect_kind",
    "KINDS",
]

KINDS = ("case", "state", "chain", "plan")
_KIND_TEXT = {
    "case": "a case file (targets)",
    "state": "a state file (joint angles q_deg)",
    "chain": "a chain file (modules, side_a, side_b)",
    "plan": "the plan.json of a plan (smsrs-plan plan)",
}
_KIND_USE = {
    "case": "a case is the task of `smsrs-plan ik` or the --to of `smsrs-plan plan`",
    "state": "a state is the --from or --to of `smsrs-plan plan`",
    "chain": "a chain goes to --chain",
    "plan": "a plan.json is the --from of the next `smsrs-plan plan`",
}


def printable(text: object) -> str:
    """``text`` as one printable line: control characters (a newline in a file name or a key)
    and bytes that are not UTF-8 (a file name from the OS) become backslash escapes."""
    text = str(text).encode("utf-8", "surrogateescape").decode("utf-8", "backslashreplace")
    return "".join(
        c if c.isprintable() else c.encode("unicode_escape").decode("ascii") for c in text
    )


class InputError(ValueError):
    """A file (or a command-line value) that cannot be used as given.

    ``str(err)`` is a single line: ``<file>: <field>: <what is wrong>``.
    """

    def __init__(self, source: str | os.PathLike, field: str | None, problem: str):
        self.source = str(source)
        self.field = field
        self.problem = problem
        where = f"{self.source}: {field}" if field else self.source
        super().__init__(printable(f"{where}: {problem}"))


def read_bytes(
    path: str | os.PathLike,
    kind: str | None = None,
    *,
    max_bytes: int | None = None,
    what: str | None = None,
) -> bytes:
    """The bytes of the regular file ``path``, at most ``bounds.INPUT_MAX_BYTES[kind]`` of them
    (``kind`` None: the largest bound; ``max_bytes``: this bound instead, for a file described
    as ``what`` in the message). A larger file is refused by its size before it is read, and
    none is read past the bound (one that grows, or reports no size); a FIFO, a device or a
    folder is refused without waiting on it. Errors: InputError naming the file."""
    path = Path(path)
    limit = _input_limit(kind) if max_bytes is None else max_bytes
    try:
        # O_NONBLOCK: a FIFO in the file's place is refused below instead of waiting for a writer
        fd = os.open(path, os.O_RDONLY | os.O_NONBLOCK)
        with open(fd, "rb") as fh:
            st = os.fstat(fd)
            if not stat.S_ISREG(st.st_mode):
                raise InputError(path, None, "is not a regular file")
            if st.st_size > limit:
                raise InputError(path, None, _too_large(st.st_size, limit, kind, what=what))
            raw = fh.read(limit + 1)
    except FileNotFoundError:
        raise InputError(path, None, "no such file") from None
    except IsADirectoryError:
        raise InputError(path, None, "is a folder, not a file") from None
    except OSError as err:
        raise InputError(path, None, f"cannot be read ({err.strerror or err})") from None
    if len(raw) > limit:
        raise InputError(path, None, _too_large(len(raw), limit, kind, at_least=True, what=what))
    return raw


def read_document(path: str | os.PathLike, kind: str | None = None) -> dict[str, Any]:
    """Parse a TOML file (or JSON, by the ``.json`` suffix) into a dict; errors become InputError.

    ``kind`` (one of :data:`KINDS`): the size bound of :func:`read_bytes` for that kind of file
    (None: the largest)."""
    path = Path(path)
    raw = read_bytes(path, kind)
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
    except RecursionError:
        raise InputError(
            path, None, f"nests arrays or tables deeper than {MAX_DEPTH} levels"
        ) from None
    except ValueError as err:  # an integer of more than 4300 digits
        raise InputError(path, None, f"holds a value that cannot be read ({err})") from None
    depth = _depth(data)
    if depth > MAX_DEPTH:
        raise InputError(
            path, None, f"nests arrays or tables {depth} levels deep (at most {MAX_DEPTH})"
        )
    if not isinstance(data, dict):
        raise InputError(path, None, "must hold a table of fields at the top level")
    return data


def _input_limit(kind: str | None) -> int:
    if kind is None:
        return max(bounds.INPUT_MAX_BYTES.values())
    return bounds.INPUT_MAX_BYTES[kind]


def _too_large(
    size: int, limit: int, kind: str | None, *, at_least: bool = False, what: str | None = None
) -> str:
    what = what or (_KIND_TEXT.get(kind, "an input file") if kind else "an input file")
    more = "more than " if at_least else ""
    return f"holds {more}{size} bytes, more than the {limit} bytes of {what} this planner reads"


_REQUIRED = object()
MAX_DEPTH = (
    8  # nesting of arrays and tables in a document: the deepest field (a 4 x 4 pose) needs 5
)


def _depth(value, level: int = 0) -> int:
    """How deep lists and dicts nest in ``value`` (stops counting past MAX_DEPTH)."""
    if level > MAX_DEPTH or not isinstance(value, (list, dict)):
        return level
    items = value.values() if isinstance(value, dict) else value
    return max((_depth(v, level + 1) for v in items), default=level + 1)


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

    def string(
        self,
        key: str,
        default: Any = _REQUIRED,
        *,
        choices: tuple[str, ...] | None = None,
        name_kind: str | None = None,
    ) -> str:
        """A non-empty string; ``name_kind`` (a key of ``bounds.NAME_MAX_CHARS``): a name,
        at most that many characters."""
        value = self._get(key, default)
        if not isinstance(value, str) or not value:
            raise self.error(key, f"must be a non-empty string, not {_short(value)}")
        if choices is not None and value not in choices:
            raise self.error(key, f"must be one of {', '.join(choices)}, not {_short(value)}")
        if name_kind is not None:
            limit = bounds.NAME_MAX_CHARS[name_kind]
            if len(value) > limit:
                raise self.error(key, f"must be at most {limit} characters long, not {len(value)}")
        return value

    def boolean(self, key: str, default: bool) -> bool:
        value = self._get(key, default)
        if not isinstance(value, bool):
            raise self.error(key, f"must be true or false, not {_short(value)}")
        return value

    def integer(self, key: str, *, minimum: int | None = None) -> int:
        value = self._get(key, _REQUIRED)
        if isinstance(value, bool) or not isinstance(value, int):
            raise self.error(key, f"must be a whole number, not {_short(value)}")
        if minimum is not None and value < minimum:
            raise self.error(key, f"must be at least {minimum}, not {value}")
        return value

    def number(
        self,
        key: str,
        default: Any = _REQUIRED,
        *,
        positive: bool = False,
        nonnegative: bool = False,
        minimum: float | None = None,
        maximum: float | None = None,
        unit: str = "",
    ) -> float:
        """A finite number; ``minimum`` / ``maximum`` (inclusive) bound it, ``unit`` names the
        unit in the message."""
        value = self._get(key, default)
        return self._check_number(
            key,
            value,
            positive=positive,
            nonnegative=nonnegative,
            minimum=minimum,
            maximum=maximum,
            unit=unit,
        )

    def _check_number(
        self,
        key: str,
        value: Any,
        *,
        positive: bool = False,
        nonnegative: bool = False,
        minimum: float | None = None,
        maximum: float | None = None,
        unit: str = "",
    ) -> float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise self.error(key, f"must be a number, not {_short(value)}")
        try:
            value = float(value)
        except OverflowError:  # an integer beyond the float range
            raise self.error(
                key,
                f"must be a finite number, not an integer of about "
                f"{int(value.bit_length() * math.log10(2)) + 1} digits",
            ) from None
        if not math.isfinite(value):
            raise self.error(key, f"must be finite, not {value}")
        if positive and value <= 0:
            raise self.error(key, f"must be positive, not {value:g}")
        if nonnegative and value < 0:
            raise self.error(key, f"must not be negative, not {value:g}")
        u = f" {unit}" if unit else ""
        if minimum is not None and maximum is not None and not minimum <= value <= maximum:
            raise self.error(key, f"must be within {minimum:g} .. {maximum:g}{u}, not {value:g}")
        if minimum is not None and value < minimum:
            raise self.error(key, f"must be at least {minimum:g}{u}, not {value:g}")
        if maximum is not None and value > maximum:
            raise self.error(key, f"must be at most {maximum:g}{u}, not {value:g}")
        return value

    def array(self, key: str, shape: tuple[int, ...]) -> np.ndarray:
        """A nested list of finite numbers of exactly ``shape``."""
        import numpy as np  # here, not at import: the command line's --help needs no numpy

        value = self._get(key, _REQUIRED)
        try:
            arr = np.array(value, dtype=object)
        except (ValueError, RecursionError):
            arr = None
        if arr is None or arr.shape != shape:
            dims = " x ".join(str(n) for n in shape)
            raise self.error(
                key, f"must be a {dims} array of numbers, not {_describe_value(value)}"
            )
        flat = [self._check_number(key, v) for v in arr.ravel()]
        return np.array(flat, dtype=float).reshape(shape)

    def tables(self, key: str) -> list[Fields]:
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


def _short(value: Any, limit: int = 60) -> str:
    """``repr(value)`` cut to ``limit`` characters (a message stays one readable line)."""
    try:
        text = repr(value)
    except (RecursionError, ValueError):  # nested too deep, or an integer of > 4300 digits
        text = f"a {type(value).__name__}"
    return text if len(text) <= limit else text[: limit - 3] + "..."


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
        raise InputError(
            path, None, f"is {_KIND_TEXT[found]}, not {_KIND_TEXT[kind]}: {_KIND_USE[found]}"
        )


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
    kinds: list[str | None] = [k for k in ("state", "case", "chain") if k in what] or [None]
    parts = []
    for kind in kinds:
        names = bundled_names(kind)
        label = "bundled" if kind is None else f"{kind}s"
        parts.append(f"{label}: {', '.join(names) or 'none'}")
    text = "; ".join(parts)
    return text if kinds == [None] else "bundled " + text


def is_bundled_name(text: str) -> bool:
    """Whether ``text`` means a bundled file: a bare name (no folder, no ``.toml`` / ``.json``
    suffix) that one of the bundled files has. Anything else is a path."""
    return (
        "/" not in text
        and os.sep not in text
        and not text.endswith((".toml", ".json"))
        and text in bundled_names()
    )


def resolve_file(
    name_or_path: str | os.PathLike, *, what: str, relative_to: Path | None = None
) -> Path:
    """Turn ``case1`` / ``smsrs9`` / ``path/to/file.toml`` into an existing file.

    The rule: a bundled name (``case1``, ``smsrs9``: no folder, no suffix) is always the bundled
    file, whatever lies in the working folder (write ``./case1`` for a file of that name); any
    other value is a path, relative to ``relative_to`` when given (the folder of the file that
    names it), else to the working folder -- except that ``case1.toml``, when no such file
    exists there, is the bundled one too.
    """
    text = os.fspath(name_or_path)
    if isinstance(text, bytes):
        text = os.fsdecode(text)
    if not text:
        raise InputError("''", None, f"an empty {what} name")
    if isinstance(name_or_path, str) and is_bundled_name(text):
        return bundled_dir() / f"{text}.toml"
    candidates = [Path(text)]
    if relative_to is not None and not Path(text).is_absolute():
        candidates.insert(0, relative_to / text)
    for cand in candidates:
        try:
            if cand.is_file():
                return cand
            if cand.exists():
                raise InputError(cand, None, f"is not a file (a {what} file was expected)")
        except OSError as err:  # a name too long, a loop of links ...
            raise InputError(
                text, None, f"cannot be used as a {what} file ({err.strerror or err})"
            ) from None
    if (
        "/" not in text
        and os.sep not in text
        and text.endswith(".toml")
        and is_bundled_name(text[:-5])
    ):
        return bundled_dir() / text  # case1.toml with no such file here: the bundled one
    raise InputError(
        text, None, f"no such {what} file, and not a bundled name ({_bundled_text(what)})"
    )
