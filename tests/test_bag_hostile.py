"""Hostile and huge ROS bags (issue 37): every bag here is built for real, with rosbags'
writers and the hostile pieces of :mod:`ros_bags`, and read in a child process under an
address-space limit, so that a bomb that got through would fail there (and show in its peak
memory) rather than take the machine.

Each case must end in :class:`vcs.FileFormatError` or :class:`vcs.InputError` naming the
bag, or load what the bag holds; the seeded fuzz at the end cuts, flips and edits one small
bag of each storage and asks the same of a few hundred mutants.
"""

from __future__ import annotations

import json
import os
import random
import sqlite3
import struct
import subprocess
import sys
import time
from collections import Counter
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pytest

pytest.importorskip("rosbags", reason="the ros extra: pip install 'visual-cspace[ros]'")

from ros_bags import (  # noqa: E402  (rosbags)
    IMAGE_TOPIC,
    JOINT_TOPIC,
    NS,
    RosBag,
    add_mcap_crcs,
    jpeg_declaring,
    png_declaring,
    zstd_raw,
    zstd_zeros,
)

T0 = 1_700_000_000 * NS
MS = 1_000_000
#: What the child may allocate beyond what it holds after importing vcs: the bombs below
#: expand to 1 GiB and more, so they fail here unless refused before they allocate.
LIMIT_MB = 600
GIB = 1 << 30

# -- reading in a child ----------------------------------------------------------------------

_CHILD = r"""
import hashlib, json, os, re, resource, signal, sys, time
jobs, limit_mb, fsize_mb = json.loads(sys.argv[1]), int(sys.argv[2]), int(sys.argv[3])
import numpy as np
import vcs
from vcs.io import read_bag

def status(field):
    with open("/proc/self/status") as fh:
        return int(re.search(field + r":\s+(\d+)", fh.read()).group(1)) * 1024

class Hung(BaseException):  # not an Exception: nothing in vcs may catch it
    pass

def on_alarm(*_):
    raise Hung()

signal.signal(signal.SIGALRM, on_alarm)
signal.signal(signal.SIGXFSZ, signal.SIG_IGN)  # a file over RLIMIT_FSIZE: EFBIG, not death
if limit_mb:
    _, hard = resource.getrlimit(resource.RLIMIT_AS)
    resource.setrlimit(resource.RLIMIT_AS, (status("VmSize") + (limit_mb << 20), hard))
if fsize_mb:
    resource.setrlimit(resource.RLIMIT_FSIZE, (fsize_mb << 20, resource.RLIM_INFINITY))
for job in jobs:
    with open("/proc/self/clear_refs", "w") as fh:
        fh.write("5")  # resets VmHWM to what is resident now
    base = status("VmRSS")
    start = time.monotonic()
    result = {"id": job["id"]}
    signal.alarm(job.get("timeout", 20))
    try:
        sightings, report = read_bag(job["path"], job["image"], job["joint"], **job["kwargs"])
        digest = hashlib.sha256(sightings.images.tobytes())
        digest.update(np.ascontiguousarray(sightings.q).tobytes())
        digest.update(repr((sightings.images.shape, sightings.joint_names)).encode())
        result.update(outcome="loaded", digest=digest.hexdigest(), paired=report.paired)
    except Hung:
        result.update(outcome="hung")
    except (vcs.FileFormatError, vcs.InputError) as exc:
        named = os.path.basename(job["path"].rstrip("/")) in str(exc)
        result.update(outcome="refused" if named else "unnamed")
        result.update(error=type(exc).__name__, message=str(exc))
    except BaseException as exc:
        result.update(outcome="escaped", error=type(exc).__name__, message=str(exc)[:300])
    finally:
        signal.alarm(0)
    result.update(peak_mb=(status("VmHWM") - base) / 2**20, seconds=time.monotonic() - start)
    print(json.dumps(result), flush=True)
"""


def read_in_child(
    jobs: list[dict[str, Any]],
    *,
    limit_mb: int = LIMIT_MB,
    fsize_mb: int = 0,
    env: dict[str, str] | None = None,
    timeout: float = 120,
) -> list[dict[str, Any]]:
    """Each job (``path``, ``kwargs``, optional ``image``/``joint`` topics) read by
    :func:`vcs.io.read_bag` in one child process under ``RLIMIT_AS`` (its size after the
    imports plus ``limit_mb``); one result per job, in order. A job the child never finished
    (it died: the kernel, a crash) is ``crashed``."""
    for k, job in enumerate(jobs):
        job.setdefault("id", k)
        job.setdefault("image", IMAGE_TOPIC)
        job.setdefault("joint", JOINT_TOPIC)
        job.setdefault("kwargs", {})
        job["path"] = str(job["path"])
    proc = subprocess.run(
        [sys.executable, "-c", _CHILD, json.dumps(jobs), str(limit_mb), str(fsize_mb)],
        capture_output=True,
        text=True,
        timeout=timeout,
        env={**os.environ, **(env or {})},
    )
    done = {r["id"]: r for r in map(json.loads, proc.stdout.splitlines())}
    return [
        done.get(job["id"], {"outcome": "crashed", "stderr": proc.stderr[-2000:]}) for job in jobs
    ]


# -- the bags --------------------------------------------------------------------------------


def _picture(k: int, size: int = 16) -> np.ndarray:
    rng = np.random.default_rng(k)
    return rng.integers(0, 256, (size, size, 3), dtype=np.uint8)


def small_bag(
    folder: Path,
    storage: str,
    *,
    name: str = "robot",
    frames: int = 4,
    codec: str | None = None,
    **options: Any,
) -> Path:
    """A bag of ``frames`` 16x16 frames (raw rgb8, or ``codec`` PNG/JPEG) at 10 Hz, each with
    a joint state 2 ms later; ``options`` go to :class:`RosBag`."""
    bag = RosBag(folder, storage, name, **options)
    for k in range(frames):
        t = T0 + k * 100 * MS
        if codec:
            bag.compressed(t, _picture(k), codec=codec)
        else:
            bag.image(t, _picture(k))
        bag.joint_state(t + 2 * MS, ["x", "y"], [0.1 * k, -0.2 * k])
    return bag.close()


def storage_file(bag: Path) -> Path:
    """The one storage file of a ROS 2 bag folder (a ROS 1 bag is its own)."""
    if bag.is_file():
        return bag
    return next(p for p in bag.iterdir() if p.name != "metadata.yaml")


def _set_topic_count(bag: Path, topic: str, count: Any) -> None:
    """``metadata.yaml`` of a ROS 2 bag, the message count of ``topic`` set to ``count``."""
    from ruamel.yaml import YAML

    yaml = YAML(typ="safe")
    meta = yaml.load((bag / "metadata.yaml").read_text())
    for entry in meta["rosbag2_bagfile_information"]["topics_with_message_count"]:
        if entry["topic_metadata"]["name"] == topic:
            entry["message_count"] = count
    with (bag / "metadata.yaml").open("w") as fh:
        yaml.dump(meta, fh)


def _cdr_image_prefix(height: int, width: int, step: int, encoding: str = "mono8") -> bytes:
    """The CDR bytes of a ``sensor_msgs/Image`` up to its data, which is to hold
    ``height * step`` bytes: what a message bomb expands to before its zeros."""
    from rosbags.typesys import Stores, get_typestore

    ts = get_typestore(Stores.ROS2_HUMBLE)
    types = ts.types
    header = types["std_msgs/msg/Header"](
        stamp=types["builtin_interfaces/msg/Time"](sec=T0 // NS, nanosec=0), frame_id="camera"
    )
    msg = types["sensor_msgs/msg/Image"](
        header=header,
        height=height,
        width=width,
        encoding=encoding,
        is_bigendian=0,
        step=step,
        data=np.zeros(0, np.uint8),
    )
    raw = bytes(ts.serialize_cdr(msg, "sensor_msgs/msg/Image"))
    return raw[:-4] + struct.pack("<I", height * step)  # the data's length, then the data


def _replace_first_image_blob(db3: Path, blob: bytes) -> None:
    with sqlite3.connect(db3) as db:
        (topic_id,) = db.execute("SELECT id FROM topics WHERE name = ?", (IMAGE_TOPIC,)).fetchone()
        (row,) = db.execute(
            "SELECT min(id) FROM messages WHERE topic_id = ?", (topic_id,)
        ).fetchone()
        db.execute("UPDATE messages SET data = ? WHERE id = ?", (blob, row))
    db.close()


def bag_with_frame(folder: Path, storage: str, data: bytes, codec: str = "png") -> Path:
    """A bag whose first frame is the compressed ``data`` (then three good ones)."""
    bag = RosBag(folder, storage)
    bag.compressed(T0, _picture(0), codec=codec, data=data)
    for k in range(4):
        t = T0 + k * 100 * MS
        if k:
            bag.compressed(t, _picture(k), codec=codec)
        bag.joint_state(t + 2 * MS, ["x", "y"], [0.1 * k, -0.2 * k])
    return bag.close()


def message_bomb(folder: Path) -> Path:
    """A message-compressed sqlite3 bag whose first frame's 33 KB of zstd expand to a 1 GiB
    mono8 Image (16384 rows of 65536 bytes), as rosbag2 compresses each message."""
    bag = small_bag(folder, "sqlite3", compression="message")
    bomb = zstd_raw(_cdr_image_prefix(16384, 65536, 65536)) + zstd_zeros(GIB)
    _replace_first_image_blob(storage_file(bag), bomb)
    return bag


def file_bomb(folder: Path, size: int = 4 * GIB) -> Path:
    """A file-compressed sqlite3 bag whose 131 KB of zstd expand to its database followed by
    4 GiB of zeros (a database that sqlite reads, padded)."""
    from backports import zstd

    bag = small_bag(folder, "sqlite3", compression="file")
    packed = storage_file(bag)
    database = zstd.decompress(packed.read_bytes())
    packed.write_bytes(zstd_raw(database) + zstd_zeros(size))
    return bag


def chunk_bomb(folder: Path, *, mcap_crcs: bool = False) -> Path:
    """An mcap bag in zstd chunks, whose chunk expands to its records followed by 1 GiB of
    zeros, more than the chunk says it holds."""
    return small_bag(
        folder, "mcap", compression="storage", compressor=lambda d: zstd_raw(d) + zstd_zeros(GIB)
    )


def ros1_chunk_bomb(folder: Path, codec: str) -> Path:
    """A ROS 1 bag in ``codec`` chunks, whose chunk expands to its records and 1 GiB more."""
    import bz2

    import lz4.frame

    def pad(data: bytes) -> bytes:
        zeros = bytes(16 << 20)
        if codec == "lz4":
            packer = lz4.frame.LZ4FrameCompressor(compression_level=0)
            body = packer.begin() + packer.compress(data)
            return body + b"".join(packer.compress(zeros) for _ in range(64)) + packer.flush()
        # bzip2 streams may follow each other, and the zeros' stream is 138 bytes
        return bz2.compress(data) + bz2.compress(zeros) * 64

    return small_bag(folder, "ros1", compression=codec, compressor=pad)


#: Message types a bag may define for itself, each lacking a field the reader takes or
#: giving it another type: the bag's definition is what rosbags deserialises with.
OWN_TYPES: dict[str, tuple[str, str]] = {
    "image without header": (
        "sensor_msgs/msg/Image",
        "uint32 height\nuint32 width\nstring encoding\nuint8 is_bigendian\nuint32 step\n"
        "uint8[] data\n",
    ),
    "image data a string": (
        "sensor_msgs/msg/Image",
        "std_msgs/Header header\nuint32 height\nuint32 width\nstring encoding\n"
        "uint8 is_bigendian\nuint32 step\nstring data\n",
    ),
    "image height a float": (
        "sensor_msgs/msg/Image",
        "std_msgs/Header header\nfloat64 height\nuint32 width\nstring encoding\n"
        "uint8 is_bigendian\nuint32 step\nuint8[] data\n",
    ),
    "image without step": (
        "sensor_msgs/msg/Image",
        "std_msgs/Header header\nuint32 height\nuint32 width\nstring encoding\n"
        "uint8 is_bigendian\nuint8[] data\n",
    ),
    "joint state without position": (
        "sensor_msgs/msg/JointState",
        "std_msgs/Header header\nstring[] name\nfloat64[] velocity\nfloat64[] effort\n",
    ),
    "joint names numbers": (
        "sensor_msgs/msg/JointState",
        "std_msgs/Header header\nint32[] name\nfloat64[] position\nfloat64[] velocity\n"
        "float64[] effort\n",
    ),
    "joint positions strings": (
        "sensor_msgs/msg/JointState",
        "std_msgs/Header header\nstring[] name\nstring[] position\nfloat64[] velocity\n"
        "float64[] effort\n",
    ),
    "header stamp a float": (
        "std_msgs/msg/Header",
        "float64 stamp\nstring frame_id\n",
    ),
}


def own_type_bag(folder: Path, storage: str, case: str) -> Path:
    """A bag whose connection declares ``OWN_TYPES[case]``, with messages of that type."""
    msgtype, text = OWN_TYPES[case]
    bag = RosBag(folder, storage, msgdefs={msgtype: text})
    fields = {name for name, _ in bag.typestore.fielddefs[msgtype][1]}
    values: dict[str, Any] = {
        "height": 16,
        "width": 16,
        "encoding": "rgb8",
        "is_bigendian": 0,
        "step": 48,
        "velocity": np.zeros(0),
        "effort": np.zeros(0),
    }
    for k in range(3):
        t = T0 + k * 100 * MS
        if msgtype == "std_msgs/msg/Header":
            header = bag.typestore.types[msgtype](stamp=float(k), frame_id="camera")
        else:
            header = bag.header(t)
        image = {
            "header": header,
            "data": "x" * 768 if case == "image data a string" else _picture(k).reshape(-1),
            **values,
        }
        joint = {"header": header, "name": ["x"], "position": np.array([0.1 * k]), **values}
        if case == "joint names numbers":
            joint["name"] = np.array([7], np.int32)
        if case == "joint positions strings":
            joint["position"] = ["0.5"]
        if case == "image height a float":
            image["height"] = 16.0
        image_type = msgtype if "Image" in msgtype else "sensor_msgs/msg/Image"
        joint_type = msgtype if "JointState" in msgtype else "sensor_msgs/msg/JointState"
        bag.message(t, IMAGE_TOPIC, image_type, **_only(image, bag, image_type))
        bag.message(t + 2 * MS, JOINT_TOPIC, joint_type, **_only(joint, bag, joint_type))
    del fields
    return bag.close()


def _only(values: dict[str, Any], bag: RosBag, msgtype: str) -> dict[str, Any]:
    names = [name for name, _ in bag.typestore.fielddefs[msgtype][1]]
    return {name: values[name] for name in names}


def _fifo(folder: Path) -> Path:
    os.mkfifo(folder / "robot.bag")
    return folder / "robot.bag"


def _dev_zero(folder: Path) -> Path:
    (folder / "zero.bag").symlink_to("/dev/zero")
    return folder / "zero.bag"


def _fifo_in_folder(folder: Path) -> Path:
    bag = small_bag(folder, "sqlite3")
    storage_file(bag).unlink()
    os.mkfifo(bag / "robot.db3")
    return bag


def _mcap_named_bag(folder: Path) -> Path:
    mcap = storage_file(small_bag(folder, "mcap"))
    return mcap.rename(folder / "robot.bag")


def _truncated(storage: str) -> Callable[[Path], Path]:
    def build(folder: Path) -> Path:
        bag = small_bag(folder, storage)
        data = storage_file(bag).read_bytes()
        storage_file(bag).write_bytes(data[: len(data) // 2])
        return bag

    return build


def _count(value: Any) -> Callable[[Path], Path]:
    def build(folder: Path) -> Path:
        bag = small_bag(folder, "sqlite3")
        _set_topic_count(bag, IMAGE_TOPIC, value)
        return bag

    return build


def _many_joints(folder: Path) -> Path:
    bag = RosBag(folder, "sqlite3")
    names = [f"joint_{k}" for k in range(200)]
    for k in range(4):
        t = T0 + k * 100 * MS
        bag.image(t, _picture(k))
        bag.joint_state(t + 2 * MS, names, np.linspace(0, 1, 200) * k)
    return bag.close()


def _second_frame_large(folder: Path) -> Path:
    """A 64-megapixel PNG (in the pixel cap) after 16x16 frames: refused by its header."""
    bag = RosBag(folder, "ros1")
    for k in range(3):
        t = T0 + k * 100 * MS
        data = png_declaring(8000, 8000) if k == 1 else None
        bag.compressed(t, _picture(k), codec="png", data=data)
        bag.joint_state(t + 2 * MS, ["x", "y"], [0.1 * k, -0.2 * k])
    return bag.close()


def _mcap_crc_flip(folder: Path) -> Path:
    bag = small_bag(folder, "mcap")
    mcap = storage_file(bag)
    add_mcap_crcs(mcap)
    data = bytearray(mcap.read_bytes())
    data[len(data) // 3] ^= 0x10  # in a message's pixels: nothing but the CRC tells
    mcap.write_bytes(bytes(data))
    return bag


#: name -> (builder of the bag in an empty folder, read_bag's keyword arguments, the error)
HOSTILE: dict[str, tuple[Callable[[Path], Path], dict[str, Any], str]] = {
    "fifo": (_fifo, {}, "FileFormatError"),
    "fifo in a bag folder": (_fifo_in_folder, {}, "FileFormatError"),
    "/dev/zero": (_dev_zero, {}, "FileFormatError"),
    "mcap named .bag": (_mcap_named_bag, {}, "FileFormatError"),
    "png 20000x16000 (39 KB)": (
        lambda f: bag_with_frame(f, "sqlite3", png_declaring(20000, 16000)),
        {},
        "FileFormatError",
    ),
    "png over 2^30 pixels": (
        lambda f: bag_with_frame(f, "sqlite3", png_declaring(40000, 30000, rows=64)),
        {},
        "FileFormatError",
    ),
    "jpeg 30000x30000": (
        lambda f: bag_with_frame(f, "mcap", jpeg_declaring(30000, 30000), "jpeg"),
        {},
        "FileFormatError",
    ),
    "png 8000x8000 after 16x16": (_second_frame_large, {}, "InputError"),
    "zstd message 33 KB -> 1 GiB": (message_bomb, {}, "FileFormatError"),
    "zstd file 131 KB -> 4 GiB": (file_bomb, {}, "FileFormatError"),
    "mcap zstd chunk -> 1 GiB": (chunk_bomb, {}, "FileFormatError"),
    "ros1 lz4 chunk -> 1 GiB": (lambda f: ros1_chunk_bomb(f, "lz4"), {}, "FileFormatError"),
    "ros1 bz2 chunk -> 1 GiB": (lambda f: ros1_chunk_bomb(f, "bz2"), {}, "FileFormatError"),
    "message_count 10^12": (_count(10**12), {}, "loaded"),
    "message_count 'many'": (_count("many"), {}, "FileFormatError"),
    "message_count -4": (_count(-4), {}, "FileFormatError"),
    "max_lag 1e300": (lambda f: small_bag(f, "ros1"), {"max_lag": 1e300}, "InputError"),
    "max_lag inf": (lambda f: small_bag(f, "ros1"), {"max_lag": float("inf")}, "InputError"),
    "max_lag nan": (lambda f: small_bag(f, "ros1"), {"max_lag": float("nan")}, "InputError"),
    "200 joints": (_many_joints, {}, "loaded"),
    "mcap CRC, a flipped pixel": (_mcap_crc_flip, {}, "FileFormatError"),
    **{
        f"truncated {storage}": (_truncated(storage), {}, "FileFormatError")
        for storage in ("ros1", "sqlite3", "mcap")
    },
    **{
        f"own type: {case} ({storage})": (
            lambda f, c=case, s=storage: own_type_bag(f, s, c),
            {},
            "FileFormatError",
        )
        for case in OWN_TYPES
        for storage in ("ros1", "mcap")
    },
}


def build_hostile(root: Path, names: list[str] | None = None) -> list[dict[str, Any]]:
    """The jobs of :data:`HOSTILE` (or of ``names``), each bag built in its own folder."""
    jobs = []
    for k, name in enumerate(names or list(HOSTILE)):
        builder, kwargs, expect = HOSTILE[name]
        folder = root / f"case{k}"
        folder.mkdir()
        jobs.append({"name": name, "path": builder(folder), "kwargs": kwargs, "expect": expect})
    return jobs


# -- the hostile bags, read --------------------------------------------------------------------


@pytest.fixture(scope="module")
def hostile(tmp_path_factory) -> dict[str, tuple[dict[str, Any], dict[str, Any]]]:
    """Every bag of :data:`HOSTILE`, read in one child under the memory limit."""
    jobs = build_hostile(tmp_path_factory.mktemp("hostile"))
    return {job["name"]: (job, r) for job, r in zip(jobs, read_in_child(jobs), strict=True)}


@pytest.mark.parametrize("name", list(HOSTILE))
def test_a_hostile_bag_is_refused_naming_it_before_it_allocates(hostile, name):
    job, result = hostile[name]
    if job["expect"] == "loaded":  # a bag that lies about its size, or is large, but sound
        assert result["outcome"] == "loaded" and result["paired"] == 4, result
    else:
        assert (result["outcome"], result.get("error")) == ("refused", job["expect"]), result
    # the bombs expand to 1 GiB and more, the child may take 600 MB: refused on their headers
    assert result["peak_mb"] < 64, result


def test_the_refusals_say_what_the_bag_declared(hostile):
    said = {name: hostile[name][1].get("message", "") for name in hostile}
    assert "declares 20000x16000 pixels, more than 134217728" in said["png 20000x16000 (39 KB)"]
    assert "is 8000x8000, the first paired frame 16x16" in said["png 8000x8000 after 16x16"]
    assert (
        "expands to up to 1073741876 bytes (32842 compressed)"
        in said["zstd message 33 KB -> 1 GiB"]
    )
    assert "the size of the database its header declares" in said["zstd file 131 KB -> 4 GiB"]
    assert "expands to more than the 4853 bytes it declares" in said["mcap zstd chunk -> 1 GiB"]
    assert "it is an MCAP file" in said["mcap named .bag"]
    assert "is not a regular file" in said["fifo"] and "is not a regular file" in said["/dev/zero"]
    assert "the CRC of its data section does not match" in said["mcap CRC, a flipped pixel"]
    assert "declares 'many' messages on /camera/image_raw" in said["message_count 'many'"]
    assert "max_lag must be at most 4294967296 s" in said["max_lag 1e300"]


def _read_here(path: Path, **kwargs: Any) -> tuple[np.ndarray, np.ndarray]:
    from vcs.io import read_bag

    sightings, _ = read_bag(path, IMAGE_TOPIC, JOINT_TOPIC, **kwargs)
    return sightings.images, sightings.q


@pytest.mark.parametrize(
    ("storage", "options"),
    [
        ("sqlite3", {"compression": "file"}),
        ("sqlite3", {"compression": "message"}),
        ("mcap", {"compression": "file"}),
        ("mcap", {"compression": "message"}),
        ("mcap", {"compression": "storage"}),
        ("ros1", {"compression": "bz2"}),
        ("ros1", {"compression": "lz4"}),
    ],
)
def test_compressed_bags_read_as_the_plain_ones(tmp_path, storage, options):
    (tmp_path / "plain").mkdir()
    (tmp_path / "packed").mkdir()
    plain = _read_here(small_bag(tmp_path / "plain", storage))
    packed = _read_here(small_bag(tmp_path / "packed", storage, **options))
    np.testing.assert_array_equal(packed[0], plain[0])
    np.testing.assert_array_equal(packed[1], plain[1])


def test_mcap_crcs_that_match_read_as_without(tmp_path):
    bag = small_bag(tmp_path, "mcap")
    plain = _read_here(bag)
    add_mcap_crcs(storage_file(bag))
    checked = _read_here(bag)
    np.testing.assert_array_equal(checked[0], plain[0])


def test_a_large_frame_within_the_cap_is_read(tmp_path):
    """The pixel cap is no camera's limit: a 4000x3000 frame (12 Mpx) reads."""
    import cv2

    bag = RosBag(tmp_path, "sqlite3")
    picture = np.zeros((3000, 4000, 3), np.uint8)
    picture[::7, ::5] = 200
    bag.compressed(T0, picture, codec="png")
    bag.joint_state(T0, ["x"], [0.0])
    images, _ = _read_here(bag.close(), max_lag=0.1)
    np.testing.assert_array_equal(images[0], picture)
    del cv2


# -- a seeded fuzz -----------------------------------------------------------------------------

#: Mutants per storage: (truncations, byte flips, integer edits).
FUZZ = (25, 45, 30)


def _mutants(original: Path, storage: str, root: Path, rng: random.Random) -> list[dict]:
    """Copies of ``original`` (a bag file, or a folder of one storage file), each cut,
    flipped or with one little-endian integer of it set to an extreme."""
    import shutil

    data = storage_file(original).read_bytes()
    jobs = []
    plan = ["truncate"] * FUZZ[0] + ["flip"] * FUZZ[1] + ["integer"] * FUZZ[2]
    for k, family in enumerate(plan):
        mutant = bytearray(data)
        if family == "truncate":
            mutant = mutant[: rng.randrange(len(data))]
        elif family == "flip":
            for _ in range(rng.randint(1, 3)):
                mutant[rng.randrange(len(data))] ^= 1 << rng.randrange(8)
        else:
            width = rng.choice((2, 4, 8))
            at = rng.randrange(0, len(data) - width) & ~(width - 1)
            value = rng.choice((0, 1, (1 << (8 * width)) - 1, 1 << (8 * width - 1)))
            mutant[at : at + width] = value.to_bytes(width, "little")
        folder = root / f"{storage}-{k}"
        if original.is_dir():
            shutil.copytree(original, folder / original.name)
            target = storage_file(folder / original.name)
            path = folder / original.name
        else:
            folder.mkdir()
            target = path = folder / original.name
        target.write_bytes(bytes(mutant))
        jobs.append({"path": path, "family": family, "storage": storage})
    return jobs


def test_mutated_bags_are_refused_or_read_unchanged(tmp_path):
    """Every mutant is refused, naming the bag, or loads what the original holds; never an
    escape, a hang or a crash. ROS 1 and sqlite3 carry no checksum, so a flipped pixel or
    stamp that still parses is a recording like any other (counted, allowed); an mcap file
    with its CRCs must never load other content."""
    rng = random.Random(37)
    jobs, originals = [], {}
    for storage in ("ros1", "sqlite3", "mcap"):
        folder = tmp_path / f"original-{storage}"
        folder.mkdir()
        bag = small_bag(folder, storage, codec="png" if storage == "sqlite3" else None)
        if storage == "mcap":
            add_mcap_crcs(storage_file(bag))
        originals[storage] = len(jobs)
        jobs.append({"path": bag, "family": "original", "storage": storage})
        jobs += _mutants(bag, storage, tmp_path, rng)
    start = time.monotonic()
    results = read_in_child(jobs, timeout=240)
    outcomes: Counter[tuple[str, str, str]] = Counter()
    bad = []
    for job, result in zip(jobs, results, strict=True):
        outcome = result["outcome"]
        if outcome == "loaded":
            same = result["digest"] == results[originals[job["storage"]]]["digest"]
            outcome = "equal" if same else "changed"
        outcomes[job["storage"], job["family"], outcome] += 1
        allowed = {"refused", "equal"} | ({"changed"} if job["storage"] != "mcap" else set())
        if outcome not in allowed:
            bad.append((job["storage"], job["family"], result))
    print(
        f"\n{len(jobs)} bags in {time.monotonic() - start:.1f} s:", dict(sorted(outcomes.items()))
    )
    assert not bad, bad[:5]
