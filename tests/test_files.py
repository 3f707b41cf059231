"""Atomic writes: all or nothing, with the permissions of an ordinary file, and the
temporaries of killed saves swept."""

from __future__ import annotations

import os
import stat
import subprocess
import sys
import time

import pytest

from vcs.io.atomic import atomic_write


def test_a_written_file_has_the_mode_of_a_plain_open(tmp_path):
    plain = tmp_path / "plain"
    plain.write_bytes(b"x")
    out = atomic_write(tmp_path / "atomic", lambda fh: fh.write(b"content"))
    assert out.read_bytes() == b"content"
    assert stat.S_IMODE(os.stat(out).st_mode) == stat.S_IMODE(os.stat(plain).st_mode)


def test_a_failed_write_leaves_the_old_file_and_no_temporary(tmp_path):
    target = atomic_write(tmp_path / "f", lambda fh: fh.write(b"old"))

    def broken(fh):
        fh.write(b"half")
        raise RuntimeError("disk full")

    with pytest.raises(RuntimeError):
        atomic_write(target, broken)
    assert target.read_bytes() == b"old"
    assert [p.name for p in tmp_path.iterdir()] == ["f"]


def _temporary(folder, host, pid, age_s=0.0, name="f"):
    path = folder / f".{name}.{host}-{pid}.abcd1234.tmp"
    path.write_bytes(b"half")
    t = time.time() - age_s
    os.utime(path, (t, t))
    return path


def _dead_pid():
    proc = subprocess.Popen([sys.executable, "-c", "pass"])
    proc.wait()
    return proc.pid


def test_a_save_sweeps_the_temporaries_of_dead_writers_only(tmp_path):
    """A temporary's name holds its writer's machine and process: this machine's dead
    writers' are swept at once, a running writer's (this process's threads included) and
    other machines' only once nobody wrote to them for an hour."""
    from vcs.io.atomic import _HOST

    dead = _temporary(tmp_path, _HOST, _dead_pid())
    mine = _temporary(tmp_path, _HOST, os.getpid(), name="g")
    running = _temporary(tmp_path, _HOST, os.getppid(), name="h")
    elsewhere = _temporary(tmp_path, "00000000", 12345, name="i")
    elsewhere_old = _temporary(tmp_path, "00000000", 12345, age_s=7200, name="j")
    unnamed_old = tmp_path / ".k.abcd1234.tmp"
    unnamed_old.write_bytes(b"half")
    os.utime(unnamed_old, (time.time() - 7200,) * 2)
    user_file = tmp_path / "notes.tmp"
    user_file.write_bytes(b"mine")
    atomic_write(tmp_path / "f", lambda fh: fh.write(b"new"))
    left = {p.name for p in tmp_path.iterdir()}
    assert left == {"f", mine.name, running.name, elsewhere.name, "notes.tmp"}
    assert dead.name not in left and elsewhere_old.name not in left
    assert unnamed_old.name not in left


def test_a_missing_folder_is_named_not_the_temporary(tmp_path):
    with pytest.raises(FileNotFoundError, match=r"missing/f: cannot be written, the folder") as e:
        atomic_write(tmp_path / "missing" / "f", lambda fh: fh.write(b"x"))
    assert ".tmp" not in str(e.value)
