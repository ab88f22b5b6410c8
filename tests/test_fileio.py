"""musclefinger.fileio: atomic writers, the header-checked npz reader, the JSON reader and
the one TOML reader (size, encoding, one nesting limit, the caller's error class)."""

from __future__ import annotations

import io
import json
import os
import zipfile
from pathlib import Path

import numpy as np
import pytest

from musclefinger import errors, fileio
from musclefinger.fileio import (
    MAX_TOML_BYTES,
    MAX_TOML_NESTING,
    atomic_path,
    atomic_save_npz,
    atomic_write_json,
    atomic_write_text,
    load_json,
    load_npz,
    parse_toml,
    read_toml,
    toml_nesting,
)
from musclefinger.muscles import load_muscles
from musclefinger.ocp import load_problem, loads_problem

RE = errors.ResultError


def _files(folder: Path) -> list[str]:
    return sorted(p.name for p in folder.iterdir())


# --------------------------------------------------------------------------------------
# atomic writers
# --------------------------------------------------------------------------------------
def test_atomic_write_replaces_and_leaves_no_temporary(tmp_path):
    path = tmp_path / "sub" / "a.txt"
    assert atomic_write_text(path, "one\n") == path  # the folder is created
    atomic_write_text(path, "two\n")
    assert path.read_text() == "two\n" and _files(path.parent) == ["a.txt"]
    umask = os.umask(0)
    os.umask(umask)
    assert path.stat().st_mode & 0o777 == 0o666 & ~umask  # not mkstemp's 0600


def test_failed_json_write_keeps_the_old_file(tmp_path):
    path = tmp_path / "summary.json"
    atomic_write_json(path, {"a": np.float64(1.5), "b": np.array([1, 2]), "c": float("nan")})
    before = path.read_text()
    assert json.loads(before) == {"a": 1.5, "b": [1, 2], "c": None}
    with pytest.raises(TypeError):
        atomic_write_json(path, {"a": object()})  # not serialisable
    assert path.read_text() == before and _files(tmp_path) == ["summary.json"]


def test_failed_replace_keeps_the_old_file(tmp_path, monkeypatch):
    path = tmp_path / "a.npz"
    atomic_save_npz(path, x=np.arange(3))

    def fail(src, dst):
        raise OSError("disk full (simulated)")

    monkeypatch.setattr(fileio.os, "replace", fail)
    with pytest.raises(OSError, match="simulated"):
        atomic_save_npz(path, x=np.arange(5))
    monkeypatch.undo()
    assert load_npz(path)["x"].tolist() == [0, 1, 2] and _files(tmp_path) == ["a.npz"]


def test_npz_compressed_or_not(tmp_path):
    a, b = tmp_path / "a.npz", tmp_path / "b.npz"
    atomic_save_npz(a, x=np.zeros(1000))
    atomic_save_npz(b, compressed=False, x=np.zeros(1000))
    assert a.stat().st_size < b.stat().st_size
    assert np.array_equal(load_npz(a)["x"], load_npz(b)["x"])


def test_atomic_path_moves_on_success_and_removes_on_failure(tmp_path):
    path = tmp_path / "f.casadi"
    with atomic_path(path, prefix=".f-", suffix=".casadi") as tmp:
        assert tmp.parent == tmp_path and tmp.name.startswith(".f-")
        tmp.write_text("new")
    assert path.read_text() == "new" and _files(tmp_path) == ["f.casadi"]
    with pytest.raises(RuntimeError), atomic_path(path) as tmp:
        tmp.write_text("partial")
        raise RuntimeError("the writer failed")
    assert path.read_text() == "new" and _files(tmp_path) == ["f.casadi"]


# --------------------------------------------------------------------------------------
# the npz reader: members checked from their headers
# --------------------------------------------------------------------------------------
def _npz_bytes(**arrays) -> bytes:
    buf = io.BytesIO()
    np.savez(buf, **arrays)
    return buf.getvalue()


def _huge_member(tmp: Path) -> Path:
    """A zip whose member declares shape (10**12,) float64 but holds 16 bytes."""
    header = io.BytesIO()
    np.lib.format.write_array_header_1_0(
        header, {"descr": "<f8", "fortran_order": False, "shape": (10 ** 12,)})
    data = header.getvalue() + b"\0" * 16  # the header writer writes the magic too
    path = tmp / "huge.npz"
    with zipfile.ZipFile(path, "w") as zf:
        zf.writestr("t_s.npy", data)
    return path


def _not_npy_member(tmp: Path) -> Path:
    path = tmp / "odd.npz"
    with zipfile.ZipFile(path, "w") as zf:
        zf.writestr("notes.txt", "hello")
    return path


def _corrupt_member(tmp: Path) -> Path:
    path = tmp / "bad.npz"
    with zipfile.ZipFile(path, "w") as zf:
        zf.writestr("t_s.npy", b"\x93NUMPY garbage")
    return path


def _pickled(tmp: Path) -> Path:
    path = tmp / "pickle.npz"
    path.write_bytes(_npz_bytes(t_s=np.array([{"a": 1}], dtype=object)))
    return path


@pytest.mark.parametrize("make, needles", [
    pytest.param(_corrupt_member, ["bad.npz", "t_s", "corrupt"], id="corrupt-member"),
    pytest.param(_huge_member, ["huge.npz", "t_s", "1000000000000"], id="huge-shape"),
    pytest.param(_not_npy_member, ["odd.npz", "notes"], id="not-an-array"),
    pytest.param(_pickled, ["pickle", "t_s"], id="pickle"),
])
def test_npz_members_are_checked_from_their_headers(make, needles, tmp_path):
    with pytest.raises(RE) as exc:
        load_npz(make(tmp_path))
    for needle in needles:
        assert needle in str(exc.value), (needle, str(exc.value))


def test_npz_required_arrays(tmp_path):
    path = tmp_path / "few.npz"
    path.write_bytes(_npz_bytes(t_s=np.zeros(2)))
    assert set(load_npz(path, ("t_s",))) == {"t_s"}
    with pytest.raises(RE, match="lacks required arrays"):
        load_npz(path, ("t_s", "q"))


# --------------------------------------------------------------------------------------
# the JSON reader
# --------------------------------------------------------------------------------------
@pytest.mark.parametrize("data, needles", [
    pytest.param(b"[1, 2]", ["s.json", "object", "list"], id="list"),
    pytest.param(b'"x"', ["s.json", "str"], id="string"),
    pytest.param(b"3", ["s.json", "int"], id="number"),
    pytest.param(b"null", ["s.json", "NoneType"], id="null"),
    pytest.param(b'{"a": "\xff"}', ["s.json", "UTF-8", "0xff"], id="not-utf8"),
    pytest.param(b"{1}", ["s.json", "malformed"], id="malformed"),
    pytest.param(b"[" * 200000, ["s.json"], id="deep"),
])
def test_json_reader_refuses(data, needles, tmp_path):
    path = tmp_path / "s.json"
    path.write_bytes(data)
    with pytest.raises(RE) as exc:
        load_json(path)
    for needle in needles:
        assert needle in str(exc.value), (needle, str(exc.value))


# --------------------------------------------------------------------------------------
# the TOML reader: one nesting limit, the caller's error class
# --------------------------------------------------------------------------------------
def _nested(depth: int) -> str:
    return "[" * depth + "]" * depth


def test_nesting_counter():
    assert toml_nesting("x = " + _nested(3)) == (3, 1)
    assert toml_nesting('a = 1\nb = "[[[["  # [[[[\nc = [[1]]\n') == (2, 3)
    assert toml_nesting("s = '''\n[[[[\n'''\nt = {a = [1]}\n") == (2, 4)


def test_one_nesting_limit_for_every_kind():
    ok = parse_toml("x = " + _nested(MAX_TOML_NESTING), errors.MuscleFileError, what="muscle file")
    assert "x" in ok
    for error in (errors.MuscleFileError, errors.ProblemFileError, errors.SweepError):
        with pytest.raises(error, match="nested too deeply") as exc:
            parse_toml("x = " + _nested(MAX_TOML_NESTING + 1), error, what="TOML file")
        assert exc.value.value == f"depth {MAX_TOML_NESTING + 1}"


def test_the_nesting_limit_in_a_muscle_file(finger, tmp_path):
    path = tmp_path / "m.toml"
    path.write_text('format = "musclefinger-muscles"\nversion = 1\n\n'
                    f"x = {_nested(MAX_TOML_NESTING + 1)}\n")
    with pytest.raises(errors.MuscleFileError, match="nested too deeply") as exc:
        load_muscles(finger, path)
    assert str(path) in str(exc.value) and f"depth {MAX_TOML_NESTING + 1}" in str(exc.value)
    assert "line 4" in str(exc.value)


def test_the_nesting_limit_in_a_problem_file(tmp_path):
    path = tmp_path / "p.toml"
    path.write_text(f"[problem]\nname = 'p'\n[start]\nx = {_nested(MAX_TOML_NESTING + 1)}\n")
    with pytest.raises(errors.ProblemFileError, match="nested too deeply") as exc:
        load_problem(path)
    assert str(path) in str(exc.value) and "line 4" in str(exc.value)
    with pytest.raises(errors.ProblemFileError, match="nested too deeply"):
        loads_problem(path.read_text())


def test_toml_size_encoding_and_syntax(tmp_path):
    big = tmp_path / "big.toml"
    big.write_text("# " + "x" * MAX_TOML_BYTES + "\n")
    with pytest.raises(errors.MuscleFileError, match="too large for a muscle file") as exc:
        read_toml(big, errors.MuscleFileError, "muscle file")
    assert str(big) in str(exc.value)
    latin = tmp_path / "latin.toml"
    latin.write_bytes('a = 1\nname = "Müller"\n'.encode("latin-1"))
    with pytest.raises(errors.ProblemFileError, match="not UTF-8.*line 2") as exc:
        read_toml(latin, errors.ProblemFileError, "problem file")
    assert "0xfc" in str(exc.value)
    bom = tmp_path / "bom.toml"
    bom.write_bytes(b"\xef\xbb\xbfa = 1\n")
    assert read_toml(bom, errors.MuscleFileError, "muscle file") == {"a": 1}
    with pytest.raises(errors.MuscleFileError, match="not found"):
        read_toml(tmp_path / "none.toml", errors.MuscleFileError, "muscle file")
    with pytest.raises(errors.ProblemFileError, match="malformed TOML") as exc:
        parse_toml("a = 1\nb = = 2\n", errors.ProblemFileError, what="problem file")
    assert exc.value.element == "line 2, column 5"
