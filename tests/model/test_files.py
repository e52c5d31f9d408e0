"""model/files.py: documents, typed fields with one-line errors, bundled names, atomic writes."""

import json
import os

import numpy as np
import pytest

from smsrs_plan.model.files import Fields, InputError, bundled_names, read_document, resolve_file
from smsrs_plan.writing import write_atomic


def test_toml_and_json_read_alike(tmp_path):
    (tmp_path / "a.toml").write_text('x = 1.5\nname = "n"\n')
    (tmp_path / "a.json").write_text(json.dumps({"x": 1.5, "name": "n"}))
    assert read_document(tmp_path / "a.toml") == read_document(tmp_path / "a.json")


@pytest.mark.parametrize(
    "content, problem",
    [
        (b"x = [1, 2", "is not valid TOML"),
        (b"\xff\xfe = 1", "is not UTF-8 text"),
    ],
)
def test_unreadable_documents(tmp_path, content, problem):
    path = tmp_path / "bad.toml"
    path.write_bytes(content)
    with pytest.raises(InputError, match=problem) as err:
        read_document(path)
    assert str(path) in str(err.value) and "\n" not in str(err.value)


def test_missing_file_and_top_level_not_a_table(tmp_path):
    with pytest.raises(InputError, match="no such file"):
        read_document(tmp_path / "none.toml")
    (tmp_path / "list.json").write_text("[1, 2]")
    with pytest.raises(InputError, match="table of fields"):
        read_document(tmp_path / "list.json")


def test_fields_name_the_field_in_errors():
    f = Fields("f.toml", {"a": "x", "n": float("inf"), "arr": [[1, 2], [3]], "t": [{"k": True}]})
    with pytest.raises(InputError, match=r"^f.toml: a: must be a number"):
        f.number("a")
    with pytest.raises(InputError, match="must be finite"):
        f.number("n")
    with pytest.raises(InputError, match="2 x 2 array"):
        f.array("arr", (2, 2))
    with pytest.raises(InputError, match=r"t\[0\]\.k: must be a number"):
        f.tables("t")[0].number("k")
    with pytest.raises(InputError, match="missing"):
        f.string("nope")
    with pytest.raises(InputError, match="is not a known field"):
        f.reject_unknown({"a"})
    assert f.number("gone", 2.0) == 2.0
    np.testing.assert_array_equal(Fields("f", {"v": [1, 2]}).array("v", (2,)), [1.0, 2.0])


def test_bundled_names_and_resolution(tmp_path, monkeypatch):
    names = bundled_names()
    assert {"case1", "case2", "case3", "contact", "current", "smsrs9"} <= set(names)
    assert resolve_file("case1", what="case").name == "case1.toml"
    assert resolve_file("case1.toml", what="case").name == "case1.toml"
    own = tmp_path / "mine.toml"
    own.write_text("x = 1\n")
    assert resolve_file(own, what="case") == own
    assert resolve_file("mine.toml", what="case", relative_to=tmp_path) == tmp_path / "mine.toml"
    with pytest.raises(InputError, match="no such case file"):
        resolve_file("case99", what="case")
    with pytest.raises(InputError, match="no such case file"):
        resolve_file(str(tmp_path / "sub" / "case1"), what="case")  # a path is never a bundled name


def test_write_atomic_replaces_whole_and_keeps_umask_permissions(tmp_path):
    path = tmp_path / "deep" / "out.txt"
    write_atomic(path, "old")
    write_atomic(path, b"new")
    assert path.read_bytes() == b"new"
    umask = os.umask(0o022)
    os.umask(umask)
    assert path.stat().st_mode & 0o777 == 0o666 & ~umask
    assert [p.name for p in path.parent.iterdir()] == ["out.txt"]  # no temporary file left


def test_write_atomic_writes_text_as_utf8_with_newlines_as_given(tmp_path):
    path = tmp_path / "out.txt"
    write_atomic(path, "a \u00b0\nb\r\n")
    assert path.read_bytes() == "a \u00b0\nb\r\n".encode()


def test_write_atomic_failure_leaves_the_old_file(tmp_path):
    path = tmp_path / "out.txt"
    write_atomic(path, "old")

    class Boom:
        def __len__(self):
            raise RuntimeError("boom")

    with pytest.raises(TypeError):
        write_atomic(path, Boom())
    assert path.read_text() == "old"
    assert [p.name for p in tmp_path.iterdir()] == ["out.txt"]
