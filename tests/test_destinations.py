"""A save writes a new file or replaces a regular one, nothing else: a rename over a FIFO,
a device, a socket or a symlink would swap what the user pointed at for a file."""

from __future__ import annotations

import os
import socket
import stat

import numpy as np
import pytest

from vcs.app.cli import main
from vcs.errors import InputError
from vcs.io import Sightings
from vcs.io.atomic import atomic_write
from vcs.io.via_points import write_via_points


def _fifo(path):
    os.mkfifo(path)
    return path


def _symlink(path):
    target = path.parent / "target.csv"
    target.write_text("kept\n")
    os.symlink(target, path)
    return path


def _socket(path):
    sock = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
    sock.bind(str(path))
    sock.close()
    return path


def _device(path):
    if os.geteuid() != 0:
        pytest.skip("making a device node needs root")
    os.mknod(path, stat.S_IFCHR | 0o600, os.makedev(1, 7))  # /dev/full's numbers
    return path


KINDS = {"fifo": _fifo, "symlink": _symlink, "socket": _socket, "device": _device}


def _untouched(path, kind):
    mode = os.lstat(path).st_mode
    if kind == "symlink":
        assert stat.S_ISLNK(mode) and (path.parent / "target.csv").read_text() == "kept\n"
    else:
        assert not stat.S_ISREG(mode)


@pytest.mark.parametrize("kind", sorted(KINDS))
def test_a_save_refuses_what_is_not_a_regular_file_and_leaves_it(tmp_path, kind):
    dest = KINDS[kind](tmp_path / "out.csv")
    with pytest.raises(InputError, match="symlink" if kind == "symlink" else "not a regular"):
        write_via_points(dest, np.zeros((2, 2)), ["a", "b"])
    _untouched(dest, kind)
    assert [p.name for p in tmp_path.iterdir() if p.name.endswith(".tmp")] == []


def test_the_sightings_refuse_a_fifo_in_place_of_their_file(tmp_path):
    dest = _fifo(tmp_path / "s.npz")
    s = Sightings(np.zeros((3, 4, 4, 3), np.uint8), np.arange(6.0).reshape(3, 2))
    with pytest.raises(InputError, match="not a regular file"):
        s.save(dest)
    assert stat.S_ISFIFO(os.lstat(dest).st_mode)


def test_a_name_ending_in_a_separator_is_a_folder_not_a_file(tmp_path):
    with pytest.raises(InputError, match="names a folder"):
        atomic_write(f"{tmp_path}/newdir/", lambda fh: fh.write(b"x"))
    assert not (tmp_path / "newdir").exists()
    with pytest.raises(IsADirectoryError):
        atomic_write(f"{tmp_path}/", lambda fh: fh.write(b"x"))


def test_a_regular_file_is_replaced_whole(tmp_path):
    dest = tmp_path / "out.csv"
    dest.write_text("old\n")
    write_via_points(dest, [[1.0, 2.0]], ["a", "b"])
    assert dest.read_text().splitlines()[1] == "1.000000,2.000000"


@pytest.mark.parametrize("kind", ["fifo", "symlink"])
def test_the_command_line_refuses_such_an_out_before_any_work(tmp_path, capsys, kind):
    dest = KINDS[kind](tmp_path / "irep.vcs")
    argv = ["discover", "--images", str(tmp_path / "none"), "--q", "x.csv", "--out", str(dest)]
    code = main(argv)
    assert code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("vcs: error: --out ")
    _untouched(dest, kind)


def test_the_command_line_refuses_an_out_that_names_a_folder(tmp_path, capsys):
    code = main(
        ["discover", "--images", str(tmp_path), "--q", "x.csv", "--out", f"{tmp_path}/new/"]
    )
    assert code == 2
    assert "names a folder" in capsys.readouterr().err
    assert not (tmp_path / "new").exists()
