"""The one atomic write: the target is the old content or the new, never half; nothing is left
behind on an error; new files and directories get the mode ``open`` / ``mkdir`` would give."""

from __future__ import annotations

import os
import stat

import pytest

from gp3_ros.core.files import (atomic_path, default_dir_mode, default_file_mode, write_atomic,
                                write_json_atomic)


def mode_of(p) -> int:
    return stat.S_IMODE(os.stat(p).st_mode)


def test_write_atomic_replaces_the_file_with_the_plain_open_mode(tmp_path):
    p = tmp_path / "sub" / "a.json"
    write_json_atomic(p, {"a": 1})
    assert p.read_text() == '{\n "a": 1\n}\n' and mode_of(p) == default_file_mode()
    write_atomic(p, lambda f: f.write(b"new"))
    assert p.read_bytes() == b"new" and os.listdir(p.parent) == ["a.json"]


def test_a_failed_write_leaves_the_old_file_and_no_temp(tmp_path):
    p = tmp_path / "a.txt"
    write_atomic(p, "old")

    def half(f):
        f.write(b"ha")
        raise RuntimeError("disk full")

    with pytest.raises(RuntimeError):
        write_atomic(p, half)
    assert p.read_text() == "old" and os.listdir(tmp_path) == ["a.txt"]


def test_atomic_path_gives_a_writer_a_name_with_the_target_extension(tmp_path):
    out = tmp_path / "v.mp4"
    with atomic_path(out) as tmp:
        assert tmp.parent == tmp_path and tmp.name.endswith(".mp4") and tmp != out
        with open(tmp, "wb") as f:  # a writer that opens by name, over time
            f.write(b"frame1")
            assert not out.exists()  # nothing there until the block ends
            f.write(b"frame2")
    assert out.read_bytes() == b"frame1frame2" and mode_of(out) == default_file_mode()
    assert os.listdir(tmp_path) == ["v.mp4"]


def test_a_directory_appears_whole_replaces_the_old_one_and_an_error_keeps_it(tmp_path):
    d = tmp_path / "ep0"
    with atomic_path(d, directory=True) as tmp:
        (tmp / "a.npz").write_bytes(b"1")
        (tmp / "meta.json").write_text("{}")
        assert not d.exists()
    assert sorted(os.listdir(d)) == ["a.npz", "meta.json"] and mode_of(d) == default_dir_mode()
    with atomic_path(d, directory=True) as tmp:
        (tmp / "b.npz").write_bytes(b"2")
    assert os.listdir(d) == ["b.npz"]
    with pytest.raises(KeyboardInterrupt):
        with atomic_path(d, directory=True) as tmp:
            (tmp / "c.npz").write_bytes(b"3")
            raise KeyboardInterrupt
    assert os.listdir(d) == ["b.npz"] and os.listdir(tmp_path) == ["ep0"]
