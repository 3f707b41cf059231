"""Sightings: the container, its file format, and loading a user's own images or video."""

from __future__ import annotations

import csv
import os
import random
import subprocess
import sys
import zipfile
from pathlib import Path

import cv2
import numpy as np
import pytest

import vcs
import vcs.io.command_csv as command_csv
from vcs.errors import FileFormatError, InputError
from vcs.io.sightings import FORMAT_VERSION
from vcs.world import Sightings, demo_scene, read_q_csv, sample


@pytest.fixture(scope="module")
def sightings():
    return sample(demo_scene("arm3", noise_std=3.0), 50, seed=1, progress=False)


def test_round_trip_is_exact(tmp_path, sightings):
    path = sightings.save(tmp_path / "s.npz")
    back = Sightings.load(path)
    np.testing.assert_array_equal(back.images, sightings.images)
    np.testing.assert_array_equal(back.q, sightings.q)
    assert back.q.dtype == np.float64 and back.images.dtype == np.uint8
    assert back.camera_names == sightings.camera_names
    assert back.joint_names == ("joint1", "joint2", "joint3")
    # Saving over an existing file replaces it and leaves no temporary file behind.
    sightings[:10].save(path)
    assert len(Sightings.load(path)) == 10
    assert [p.name for p in tmp_path.iterdir()] == ["s.npz"]


def test_round_trip_several_cameras(tmp_path):
    from vcs.world import Scene

    robot = demo_scene("scara").robot
    scene = Scene(robot, cameras=[robot.ceiling_camera(), robot.side_camera()])
    s = sample(scene, 5, progress=False)
    back = Sightings.load(s.save(tmp_path / "two.npz"))
    np.testing.assert_array_equal(back.images, s.images)
    assert back.camera_names == ("ceiling", "side")
    np.testing.assert_array_equal(back.view("side"), s.images[:, 1])


@pytest.mark.parametrize("keep", [0.2, 0.6, 0.95])
def test_truncated_file_is_refused(tmp_path, sightings, keep):
    path = sightings.save(tmp_path / "s.npz")
    data = path.read_bytes()
    path.write_bytes(data[: int(len(data) * keep)])
    with pytest.raises(FileFormatError, match="truncated or corrupt"):
        Sightings.load(path)


def test_corrupt_member_is_refused(tmp_path, sightings):
    path = sightings.save(tmp_path / "s.npz")
    data = bytearray(path.read_bytes())
    mid = len(data) // 2
    data[mid : mid + 64] = bytes(64)  # damage the compressed images, keep the zip directory
    path.write_bytes(bytes(data))
    with pytest.raises(FileFormatError):
        Sightings.load(path)


def test_foreign_files_are_refused(tmp_path):
    text = tmp_path / "notes.npz"
    text.write_text("q1,q2\n1,2\n")
    with pytest.raises(FileFormatError, match="not a vcs sightings file"):
        Sightings.load(text)
    other = tmp_path / "other.npz"
    np.savez(other, images=np.zeros((2, 4, 4, 3), np.uint8), q=np.zeros((2, 2)))
    with pytest.raises(FileFormatError, match="marker"):
        Sightings.load(other)
    npy = tmp_path / "a.npy"
    np.save(npy, np.zeros(3))
    with pytest.raises(FileFormatError, match="not a vcs sightings file"):
        Sightings.load(npy)
    plain_zip = tmp_path / "z.npz"
    with zipfile.ZipFile(plain_zip, "w") as z:
        z.writestr("hello.txt", "hi")
    with pytest.raises(FileFormatError, match="not a vcs sightings file"):
        Sightings.load(plain_zip)
    with pytest.raises(FileNotFoundError):
        Sightings.load(tmp_path / "missing.npz")


def test_other_version_is_refused(tmp_path, sightings):
    path = tmp_path / "v2.npz"
    np.savez(
        path,
        format=np.array("vcs-sightings"),
        version=np.array(FORMAT_VERSION + 1),
        images=sightings.images,
        q=sightings.q,
        camera_names=np.array(["top"]),
        joint_names=np.array(["a", "b", "c"]),
    )
    with pytest.raises(FileFormatError, match="version"):
        Sightings.load(path)


def test_container_validation():
    img = np.zeros((3, 8, 8, 3), np.uint8)
    with pytest.raises(InputError, match="uint8"):
        Sightings(img.astype(float), np.zeros((3, 2)))
    with pytest.raises(InputError, match="shape"):
        Sightings(img, np.zeros((4, 2)))
    with pytest.raises(InputError, match="finite"):
        Sightings(img, np.array([[0, 1], [np.nan, 0], [0, 0]]))
    with pytest.raises(InputError, match="cameras"):
        Sightings(np.zeros((3, 2, 8, 8, 3), np.uint8), np.zeros((3, 1)), ("a", "b", "c"))
    with pytest.raises(InputError, match="joint_names"):
        Sightings(img, np.zeros((3, 2)), joint_names=("a",))
    s = Sightings(img, np.zeros(3))
    assert s.q.shape == (3, 1) and s.joint_names == ("q0",) and len(s) == 3


def _write_csv(path, q, header=None):
    lines = [",".join(header)] if header else []
    lines += [",".join(repr(float(v)) for v in row) for row in q]
    path.write_text("\n".join(lines) + "\n")


def test_from_folder(tmp_path, sightings):
    folder = tmp_path / "frames"
    folder.mkdir()
    # Names chosen so that sorting by name, not creation order, gives the frame order.
    for i in reversed(range(len(sightings))):
        bgr = cv2.cvtColor(sightings.images[i], cv2.COLOR_RGB2BGR)
        assert cv2.imwrite(str(folder / f"frame_{i:04d}.png"), bgr)
    (folder / "README.txt").write_text("not an image")
    _write_csv(tmp_path / "q.csv", sightings.q, header=["a", "b", "c"])
    s = Sightings.from_folder(folder, tmp_path / "q.csv")
    np.testing.assert_array_equal(s.images, sightings.images)  # PNG is lossless
    np.testing.assert_array_equal(s.q, sightings.q)  # repr() round-trips floats
    assert s.joint_names == ("a", "b", "c")
    _write_csv(tmp_path / "short.csv", sightings.q[:-1])
    with pytest.raises(InputError, match="49 rows"):
        Sightings.from_folder(folder, tmp_path / "short.csv")
    with pytest.raises(InputError, match="no images"):
        Sightings.from_folder(tmp_path, tmp_path / "q.csv")


def test_from_video(tmp_path, sightings):
    path = tmp_path / "babble.avi"
    h, w = sightings.images.shape[1:3]
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"MJPG"), 10, (w, h))
    assert writer.isOpened()
    for img in sightings.images:
        writer.write(cv2.cvtColor(img, cv2.COLOR_RGB2BGR))
    writer.release()
    _write_csv(tmp_path / "q.csv", sightings.q)
    s = Sightings.from_video(path, tmp_path / "q.csv", camera_name="webcam")
    assert s.images.shape == sightings.images.shape and s.camera_names == ("webcam",)
    # MJPG is lossy: frames are close, not equal, and in the right order.
    err = np.abs(s.images.astype(int) - sightings.images.astype(int)).mean(axis=(1, 2, 3))
    assert np.all(err < 6.0)
    np.testing.assert_array_equal(s.q, sightings.q)
    _write_csv(tmp_path / "long.csv", np.vstack([sightings.q, sightings.q[:1]]))
    with pytest.raises(InputError, match="frames"):
        Sightings.from_video(path, tmp_path / "long.csv")
    with pytest.raises(FileNotFoundError, match="nope.avi"):
        Sightings.from_video(tmp_path / "nope.avi", tmp_path / "q.csv")


def test_read_q_csv(tmp_path):
    p = tmp_path / "q.csv"
    p.write_text("x,y\n1,2\n\n3,4.5\n")
    q, names = read_q_csv(p)
    np.testing.assert_array_equal(q, [[1, 2], [3, 4.5]])
    assert names == ("x", "y")
    p.write_text("1,2\n3\n")
    with pytest.raises(FileFormatError, match="line 2"):
        read_q_csv(p)
    p.write_text("1,2\n3,abc\n")
    with pytest.raises(FileFormatError, match="line 2"):
        read_q_csv(p)
    p.write_text("1,2\n3,inf\n")
    with pytest.raises(FileFormatError, match="finite"):
        read_q_csv(p)


def _whole_file_q_csv(path):
    """The reference: the reader as it was before it streamed, the whole file decoded, cut
    into lines and parsed at once. Returns what it read, or its error's message."""
    raw = Path(path).read_bytes()
    try:
        text = raw.decode("utf-8-sig")
        lines = csv.reader(text.splitlines())
        rows = [(i + 1, r) for i, r in enumerate(lines) if r and any(c.strip() for c in r)]
    except UnicodeDecodeError as e:
        return f"{path}: not UTF-8 text ({e})"
    except csv.Error as e:
        return f"{path}: not a CSV ({e})"
    if not rows:
        return f"{path} has no rows"
    header = None
    try:
        [float(c) for c in rows[0][1]]
    except ValueError:
        header = tuple(c.strip() for c in rows[0][1])
        rows = rows[1:]
    if not rows:
        return f"{path} has a header but no rows"
    width = len(header) if header is not None else len(rows[0][1])
    q = np.empty((len(rows), width))
    for k, (line, row) in enumerate(rows):
        if len(row) != width:
            return f"{path}, line {line}: {len(row)} values, expected {width}"
        try:
            q[k] = [float(c) for c in row]
        except ValueError as e:
            return f"{path}, line {line}: {e}"
        if not np.all(np.isfinite(q[k])):
            return f"{path}, line {line}: values must be finite"
    return q, header


# Pieces of commands files, good and bad: every line end str.splitlines knows (and the CR LF
# a chunk may cut in two), quoted fields across lines, BOMs, bytes that are not UTF-8 (one
# cut short), NUL, words, numbers Python reads and numbers that are not finite.
_PIECES = (
    [b"1", b"2.5", b"-3", b"1e3", b" 4 ", b"1_0", b"inf", b"nan", b"x", b"\t"]
    + [b","] * 3
    + [b"\n", b"\n", b"\r\n", b"\r", b"\x0b", b"\x0c", b"\x1c", "\u2028".encode(), "\x85".encode()]
    + [b'"', b'"a\nb"']
    + [b"\xef\xbb\xbf", b"\xff", b"\xe2\x82", b"\xc3\xa9", b"\x00", b"\xed\xa0\x80"]
    + [b"\xf0\x9f\x98\x80", b"\xf0\x9f"]
)


def _commands_file(rng: random.Random) -> bytes:
    if rng.random() < 0.5:
        return b"".join(rng.choice(_PIECES) for _ in range(rng.choice([0, 1, 3, 8, 30])))
    width = rng.randint(1, 4)
    rows = [
        ",".join(rng.choice(["1", "2.5", "-3", " 4 "]) for _ in range(width))
        for _ in range(rng.randint(0, 12))
    ]
    if rng.random() < 0.5:
        rows.insert(0, ",".join(f"j{i}" for i in range(width)))
    data = b"".join(r.encode() + rng.choice([b"\n", b"\r\n", b"\r", b"\n\n"]) for r in rows)
    if data and rng.random() < 0.3:
        at = rng.randrange(len(data))
        data = data[:at] + rng.choice(_PIECES) + data[at:]
    return (b"\xef\xbb\xbf" if rng.random() < 0.2 else b"") + data


def test_read_q_csv_streams_exactly_as_the_whole_file_was_read(tmp_path, monkeypatch):
    """Chunks of 1 to 7 bytes cut every character, line end, BOM and row in two somewhere:
    the same commands, header and error messages (line numbers and byte positions) as the
    whole file read at once."""
    rng = random.Random(0)
    path = tmp_path / "q.csv"
    outcomes = set()
    for _ in range(1500):
        data = _commands_file(rng)
        path.write_bytes(data)
        monkeypatch.setattr(command_csv, "_CHUNK_BYTES", rng.choice([1, 2, 3, 5, 7, 1 << 20]))
        monkeypatch.setattr(command_csv, "_BLOCK_VALUES", rng.choice([1, 3, 1 << 17]))
        want = _whole_file_q_csv(path)
        try:
            got = read_q_csv(path)
        except FileFormatError as e:
            assert str(e) == want, data
            outcomes.add(str(e).split(": ")[-1][:12] if ", line" not in str(e) else "line")
            continue
        assert not isinstance(want, str), (data, want)
        np.testing.assert_array_equal(got[0], want[0])
        assert got[0].dtype == np.float64 and got[0].flags.c_contiguous
        assert got[1] == want[1]
        outcomes.add("read")
    # Each kind of outcome was met, not only one.
    assert {"read", "line"} <= outcomes and len(outcomes) >= 4


def test_read_q_csv_names_the_first_bad_byte_of_the_whole_file(tmp_path, monkeypatch):
    monkeypatch.setattr(command_csv, "_CHUNK_BYTES", 4)
    p = tmp_path / "q.csv"
    p.write_bytes(b"\xef\xbb\xbfx,y\r\n1,2\r\n3,4\xe2\x82")
    with pytest.raises(FileFormatError, match=r"position 13-14: unexpected end of data"):
        read_q_csv(p)
    # A bad value early and a bad byte late: the bad byte is named, as before.
    p.write_bytes(b"1,2\n3,abc\n" + b"5,6\n" * 10 + b"\xff\n")
    with pytest.raises(FileFormatError, match=r"not UTF-8 text .*byte 0xff in position 50"):
        read_q_csv(p)
    p.write_bytes(b"x,y\r\n1,2\r\n3,4\r\n")  # every CR LF cut by a 4-byte chunk somewhere
    q, names = read_q_csv(p)
    np.testing.assert_array_equal(q, [[1, 2], [3, 4]])
    assert names == ("x", "y")


def test_read_q_csv_refuses_commands_beyond_the_memory_budget(tmp_path, monkeypatch):
    p = tmp_path / "q.csv"
    p.write_text("a,b\n" + "1,2\n" * 100)
    monkeypatch.setattr(command_csv, "memory_budget", lambda: 100 * 2 * 8)
    assert read_q_csv(p)[0].shape == (100, 2)
    p.write_text("a,b\n" + "1,2\n" * 101)
    size = p.stat().st_size
    with pytest.raises(FileFormatError, match=rf"q.csv \({size} bytes\): .* more than the 1600 b"):
        read_q_csv(p)
    # One endless line is refused as it grows, not held whole first.
    monkeypatch.setattr(command_csv, "_CHUNK_BYTES", 1024)
    p.write_text("1," * 50_000 + "1\n")
    with pytest.raises(FileFormatError, match="q.csv: a line of more than 25 characters"):
        read_q_csv(p)


_PEAK_SCRIPT = """
import resource, sys
from vcs.io.sightings import read_q_csv
before = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
q, names = read_q_csv(sys.argv[1])
after = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
print(before * 1024, after * 1024, q.nbytes, q.shape[0], len(names))
"""


def test_read_q_csv_of_38_mb_takes_little_more_memory_than_its_array(tmp_path):
    """Peak resident memory (ru_maxrss, Linux: KiB) of a fresh process reading a 38 MB CSV:
    the whole-file reader grew it by 12 bytes per byte of the file (470 MB, 67 bytes per
    byte for short rows), the streaming one by the array (25 MiB) and a few MiB."""
    rng = np.random.default_rng(0)
    block = "".join(
        ",".join(f"{x:.8f}" for x in row) + "\n" for row in rng.uniform(-3, 3, (10_000, 6))
    )
    path = tmp_path / "q38.csv"
    with path.open("w") as fh:
        fh.write(",".join(f"joint_{j}" for j in range(6)) + "\n")
        for _ in range(55):
            fh.write(block)
    size = path.stat().st_size
    assert size > 37_000_000
    env = {**os.environ, "PYTHONPATH": str(Path(vcs.__file__).parents[1])}
    out = subprocess.run(
        [sys.executable, "-c", _PEAK_SCRIPT, str(path)],
        capture_output=True,
        text=True,
        env=env,
        check=True,
        timeout=300,
    ).stdout.split()
    before, after, nbytes, n_rows, n_names = map(int, out)
    assert (n_rows, n_names) == (550_000, 6)
    grown = after - before
    assert grown < nbytes + 48 * 2**20, f"{grown / 2**20:.0f} MiB for a {size}-byte CSV"


def test_damaged_pictures_csvs_and_videos_are_file_errors_without_library_lines(
    tmp_path, sightings, capfd
):
    """A picture libpng cannot decode, a CSV that is not text, a folder in place of a file: a
    FileFormatError naming the file, and nothing printed by OpenCV or libpng."""
    folder = tmp_path / "frames"
    folder.mkdir()
    for i in range(3):
        bgr = cv2.cvtColor(sightings.images[i], cv2.COLOR_RGB2BGR)
        assert cv2.imwrite(str(folder / f"f{i}.png"), bgr)
    _write_csv(tmp_path / "q.csv", sightings.q[:3])
    capfd.readouterr()
    png = bytearray((folder / "f1.png").read_bytes())
    png[100] ^= 0xFF  # inside the image data: libpng reports it on stderr
    (folder / "f1.png").write_bytes(bytes(png))
    with pytest.raises(FileFormatError, match=r"f1.png: cannot be decoded.*libpng"):
        Sightings.from_folder(folder, tmp_path / "q.csv")
    (folder / "f1.png").unlink()
    (folder / "f1.png").mkdir()
    with pytest.raises(FileFormatError, match="f1.png: is a folder"):
        Sightings.from_folder(folder, tmp_path / "q.csv")
    (folder / "f1.png").rmdir()
    (tmp_path / "latin1.csv").write_bytes("x,y\n1,2\n\xe9\n".encode("latin1"))
    with pytest.raises(FileFormatError, match="latin1.csv: not UTF-8"):
        Sightings.from_folder(folder, tmp_path / "latin1.csv")
    (tmp_path / "junk.avi").write_bytes(b"\x00" * 1000)
    with pytest.raises(FileFormatError, match="junk.avi: cannot be opened as a video"):
        Sightings.from_video(tmp_path / "junk.avi", tmp_path / "q.csv")
    with pytest.raises(FileNotFoundError, match="missing.csv"):
        read_q_csv(tmp_path / "missing.csv")
    assert capfd.readouterr().err == ""


def test_a_picture_declaring_more_pixels_than_memory_allows_is_refused_undecoded(tmp_path):
    from vcs.io.images import read_image

    png = cv2.imencode(".png", np.zeros((4, 4, 3), np.uint8))[1].tobytes()
    bomb = png[:16] + (200_000).to_bytes(4, "big") * 2 + png[24:]  # IHDR: 200000 x 200000
    (tmp_path / "bomb.png").write_bytes(bomb)
    with pytest.raises(FileFormatError, match="200000x200000 picture, more pixels"):
        read_image(tmp_path / "bomb.png")
