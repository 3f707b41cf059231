"""ROS bags in (``vcs.io.bags``): bags written with rosbags' own writers, in each storage and
encoding, read back and checked against the pictures written and a brute-force pairing."""

from __future__ import annotations

import functools
import sys
from dataclasses import dataclass

import cv2
import numpy as np
import pytest

pytest.importorskip("rosbags", reason="the ros extra: pip install 'visual-cspace[ros]'")

from ros_bags import IMAGE_TOPIC, JOINT_TOPIC, NS, STORAGES, RosBag  # noqa: E402  (rosbags)

import vcs  # noqa: E402
from vcs.app import cli  # noqa: E402
from vcs.app.cli import EXIT_BAD_INPUT, main  # noqa: E402
from vcs.io import read_bag  # noqa: E402
from vcs.world import demo_scene, sample  # noqa: E402

T0 = 1_700_000_000 * NS  # header stamps as a real clock gives them
NAMES = ("x", "y", "extra")
#: Name orders the joint-state publisher cycles through: the reader must go by name.
ORDERS = ((0, 1, 2), (2, 0, 1), (1, 2, 0))
MS = 1_000_000
#: Frames 10..16 fall in the joint states' gap and 28, 29 after their end.
DROPPED = 9


@dataclass
class Recording:
    """What a bag holds: frames at 10 Hz, joint states at 27 Hz on another phase, with
    jitter, a gap, and an earlier end."""

    pictures: np.ndarray  # (30, 64, 64, 3) RGB
    frame_times: np.ndarray  # header stamps, ns
    joint_times: np.ndarray  # header stamps, ns, in the bag's order
    positions: np.ndarray  # (n, 3) in NAMES' order


@pytest.fixture(scope="module")
def recording() -> Recording:
    s = sample(demo_scene("disk", obstacles=False), 30, seed=0, progress=False)
    rng = np.random.default_rng(1)
    i = np.arange(30)
    frame_times = T0 + i * 100 * MS + np.round(4 * MS * np.sin(i)).astype(np.int64)
    j = np.arange(76)
    joint_times = T0 - 50 * MS + j * 37 * MS + rng.integers(-2 * MS, 2 * MS, len(j))
    in_gap = (joint_times > T0 + 950 * MS) & (joint_times < T0 + 1650 * MS)
    joint_times = joint_times[~in_gap]
    positions = rng.uniform(-1, 1, (len(joint_times), 3))
    return Recording(s.images, frame_times, joint_times, positions)


def pairing(rec: Recording, max_lag: float) -> tuple[list[int], list[int]]:
    """Brute force: for each frame, the joint state nearest in header time, if within
    ``max_lag`` s; the kept frames and their joint states' rows."""
    frames, rows = [], []
    for f, t in enumerate(rec.frame_times):
        gap = np.abs(rec.joint_times - t)
        k = int(np.argmin(gap))
        if gap[k] <= max_lag * NS:
            frames.append(f)
            rows.append(k)
    return frames, rows


def write(
    tmp_path,
    rec: Recording,
    storage: str = "ros1",
    *,
    encoding: str = "rgb8",
    pad: int = 0,
    pictures: np.ndarray | None = None,
):
    """The recording as a bag; frames reach the bag 40 ms after their stamp, more than the
    lag, so pairing by the bag's time would pair them wrongly."""
    bag = RosBag(tmp_path, storage)
    pictures = rec.pictures if pictures is None else pictures
    for t, picture in zip(rec.frame_times, pictures, strict=True):
        if encoding in ("png", "jpeg"):
            bag.compressed(int(t), picture, codec=encoding, bag_ns=int(t) + 40 * MS)
        else:
            bag.image(int(t), picture, encoding=encoding, pad=pad, bag_ns=int(t) + 40 * MS)
    for k, (t, p) in enumerate(zip(rec.joint_times, rec.positions, strict=True)):
        order = ORDERS[k % 3]
        bag.joint_state(int(t), [NAMES[o] for o in order], p[list(order)], bag_ns=int(t) + MS)
    return bag.close()


@pytest.mark.parametrize("encoding", ["rgb8", "bgr8", "rgba8", "bgra8", "png"])
@pytest.mark.parametrize("storage", STORAGES)
def test_frames_are_paired_with_the_nearest_joint_state_in_header_time(
    tmp_path, recording, storage, encoding
):
    path = write(tmp_path, recording, storage, encoding=encoding)
    sightings, report = read_bag(path, IMAGE_TOPIC, JOINT_TOPIC, max_lag=0.03)
    frames, rows = pairing(recording, 0.03)
    assert report.dropped == len(recording.frame_times) - len(frames) == DROPPED
    assert (report.frames, report.paired, report.skipped) == (30, 30 - DROPPED, 0)
    assert report.joint_states == len(recording.joint_times) and report.joint_states_skipped == 0
    assert sightings.images.dtype == np.uint8 and sightings.images.shape == (21, 64, 64, 3)
    np.testing.assert_array_equal(sightings.images, recording.pictures[frames])
    np.testing.assert_array_equal(sightings.q, recording.positions[rows])
    assert sightings.joint_names == NAMES  # the first message's, in its order
    assert sightings.camera_names == (IMAGE_TOPIC,)


def test_the_default_lag_is_the_median_joint_state_period(tmp_path, recording):
    sightings, report = read_bag(write(tmp_path, recording), IMAGE_TOPIC, JOINT_TOPIC)
    period = float(np.median(np.diff(np.sort(recording.joint_times)))) / NS
    assert report.max_lag == pytest.approx(period)
    frames, rows = pairing(recording, period)
    assert report.dropped == DROPPED == 30 - len(frames)
    np.testing.assert_array_equal(sightings.q, recording.positions[rows])


def test_joints_are_picked_and_ordered_by_name(tmp_path, recording):
    path = write(tmp_path, recording)
    sightings, _ = read_bag(path, IMAGE_TOPIC, JOINT_TOPIC, joints=["y", "x"], max_lag=0.03)
    _, rows = pairing(recording, 0.03)
    assert sightings.joint_names == ("y", "x")
    np.testing.assert_array_equal(sightings.q, recording.positions[rows][:, [1, 0]])
    with pytest.raises(vcs.InputError, match="names elbow; the joints named there: x, y, extra"):
        read_bag(path, IMAGE_TOPIC, JOINT_TOPIC, joints=["x", "elbow"])


def test_mono8_and_padded_rows(tmp_path, recording):
    grey = np.stack([cv2.cvtColor(p, cv2.COLOR_RGB2GRAY) for p in recording.pictures])
    frames, _ = pairing(recording, 0.03)
    for encoding, pictures, pad in [("mono8", grey, 0), ("mono8", grey, 3), ("bgr8", None, 5)]:
        folder = tmp_path / f"{encoding}-{pad}"
        folder.mkdir()
        path = write(folder, recording, encoding=encoding, pad=pad, pictures=pictures)
        sightings, _ = read_bag(path, IMAGE_TOPIC, JOINT_TOPIC, max_lag=0.03)
        if pictures is None:
            np.testing.assert_array_equal(sightings.images, recording.pictures[frames])
        else:  # grey pictures as from_folder reads a grey file: three equal channels
            np.testing.assert_array_equal(
                sightings.images, np.repeat(grey[frames, ..., None], 3, -1)
            )


def test_jpeg_frames_and_image_transport_formats(tmp_path, recording):
    frames, _ = pairing(recording, 0.03)
    sightings, _ = read_bag(
        write(tmp_path, recording, encoding="jpeg"), IMAGE_TOPIC, JOINT_TOPIC, max_lag=0.03
    )
    error = np.abs(sightings.images.astype(int) - recording.pictures[frames]).mean()
    assert error < 3  # lossy, but in the right channel order (swapped R and B would be far off)
    picture = recording.pictures[0]
    bag = RosBag(tmp_path, "mcap", "formats")
    bag.compressed(T0, picture, fmt="rgb8; png compressed bgr8")
    ok, rgb_png = cv2.imencode(".png", picture)  # a publisher that stored the channels as rgb8
    bag.compressed(T0 + 100 * MS, picture, fmt="rgb8; png compressed rgb8", data=rgb_png.tobytes())
    bag.joint_state(T0, ["x"], [0.0])
    sightings, report = read_bag(bag.close(), IMAGE_TOPIC, JOINT_TOPIC, max_lag=1.0)
    assert report.paired == 2
    np.testing.assert_array_equal(sightings.images, [picture, picture])


def test_damaged_frames_are_skipped_and_counted(tmp_path, recording):
    bag = RosBag(tmp_path, "sqlite3")
    picture = recording.pictures[0]
    bag.image(T0, picture)
    short = picture.reshape(-1)[:-10]
    bag.raw(
        T0 + 10 * MS, height=64, width=64, encoding="rgb8", is_bigendian=0, step=192, data=short
    )
    bag.compressed(T0 + 20 * MS, picture, data=b"not a png")
    bag.image(T0 + 900 * MS, picture)  # no joint state near: dropped, not decoded
    bag.joint_state(T0, ["x"], [0.5])
    bag.joint_state(T0 + 30 * MS, ["x"], [0.6])
    sightings, report = read_bag(bag.close(), IMAGE_TOPIC, JOINT_TOPIC, max_lag=0.05)
    assert (report.frames, report.paired, report.dropped, report.skipped) == (4, 1, 1, 2)
    assert "2 skipped (undecodable)" in report.summary()
    np.testing.assert_array_equal(sightings.q, [[0.5]])


def test_messages_without_header_stamps_are_timed_by_the_bag(tmp_path, recording):
    bag = RosBag(tmp_path, "ros1")
    picture = recording.pictures[0]
    bag.image(0, picture, bag_ns=T0 + 100 * MS)
    bag.joint_state(T0, ["x"], [1.0])
    bag.joint_state(0, ["x"], [2.0], bag_ns=T0 + 95 * MS)
    bag.joint_state(T0 + 300 * MS, ["x"], [3.0])
    sightings, report = read_bag(bag.close(), IMAGE_TOPIC, JOINT_TOPIC)
    assert report.bag_time_used == 2
    np.testing.assert_array_equal(sightings.q, [[2.0]])


def test_joint_states_lacking_a_joint_are_left_out(tmp_path, recording):
    bag = RosBag(tmp_path, "mcap")
    bag.image(T0, recording.pictures[0])
    bag.joint_state(T0 - 5 * MS, ["gripper"], [0.01])  # another publisher on the topic
    bag.joint_state(T0 + 8 * MS, ["x", "y"], [0.1, 0.2])
    bag.joint_state(T0 + 9 * MS, ["x", "y"], [0.3])  # a position missing: malformed
    sightings, report = read_bag(
        bag.close(), IMAGE_TOPIC, JOINT_TOPIC, joints=["x", "y"], max_lag=0.1
    )
    assert report.joint_states == 1 and report.joint_states_skipped == 2
    np.testing.assert_array_equal(sightings.q, [[0.1, 0.2]])


def test_bad_input_is_named(tmp_path, recording):
    path = write(tmp_path, recording)
    with pytest.raises(vcs.InputError, match=r"no topic '/camera'; its topics: /camera/image_raw"):
        read_bag(path, "/camera", JOINT_TOPIC)
    with pytest.raises(vcs.InputError, match="carries sensor_msgs/msg/JointState, not"):
        read_bag(path, JOINT_TOPIC, IMAGE_TOPIC)
    with pytest.raises(vcs.InputError, match="does not exist"):
        read_bag(tmp_path / "missing.bag", IMAGE_TOPIC, JOINT_TOPIC)
    not_a_bag = tmp_path / "notes.bag"
    not_a_bag.write_text("hello")
    with pytest.raises(vcs.FileFormatError, match="not a readable ROS bag"):
        read_bag(not_a_bag, IMAGE_TOPIC, JOINT_TOPIC)
    with pytest.raises(vcs.FileFormatError, match="not a readable ROS bag"):
        read_bag(tmp_path, IMAGE_TOPIC, JOINT_TOPIC)  # a folder without metadata.yaml
    with pytest.raises(vcs.InputError, match="within max_lag=1e-06 s"):
        read_bag(path, IMAGE_TOPIC, JOINT_TOPIC, max_lag=1e-6)
    with pytest.raises(vcs.InputError, match="are both '/joint_states'"):
        read_bag(path, JOINT_TOPIC, JOINT_TOPIC)
    bag = RosBag(tmp_path, "mcap", "sizes")
    bag.image(T0, recording.pictures[0])
    bag.image(T0 + MS, recording.pictures[0][:32])
    bag.joint_state(T0, ["x"], [0.0])
    with pytest.raises(vcs.InputError, match="is 64x32, the first paired frame 64x64"):
        read_bag(bag.close(), IMAGE_TOPIC, JOINT_TOPIC, max_lag=0.1)
    bag = RosBag(tmp_path, "sqlite3", "depth")
    bag.raw(
        T0, height=2, width=2, encoding="16UC1", is_bigendian=0, step=4, data=np.zeros(8, np.uint8)
    )
    bag.joint_state(T0, ["x"], [0.0])
    with pytest.raises(vcs.InputError, match="encoding '16UC1' is not supported; supported: rgb8"):
        read_bag(bag.close(), IMAGE_TOPIC, JOINT_TOPIC, max_lag=0.1)


def test_from_bag_gives_the_sightings_of_read_bag(tmp_path, recording):
    path = write(tmp_path, recording, "mcap")
    sightings = vcs.Sightings.from_bag(path, IMAGE_TOPIC, JOINT_TOPIC, camera_name="top")
    expected = read_bag(path, IMAGE_TOPIC, JOINT_TOPIC).sightings
    np.testing.assert_array_equal(sightings.images, expected.images)
    np.testing.assert_array_equal(sightings.q, expected.q)
    assert sightings.camera_names == ("top",)
    # a bare .mcap file reads as its folder does
    mcap = next(path.glob("*.mcap"))
    np.testing.assert_array_equal(read_bag(mcap, IMAGE_TOPIC, JOINT_TOPIC).sightings.q, expected.q)


def test_without_rosbags_the_error_names_the_extra(tmp_path, monkeypatch):
    monkeypatch.setitem(sys.modules, "rosbags.highlevel", None)  # import fails
    with pytest.raises(vcs.MissingDependencyError, match=r"visual-cspace\[ros\]") as caught:
        vcs.Sightings.from_bag(tmp_path, IMAGE_TOPIC, JOINT_TOPIC)
    assert isinstance(caught.value, ImportError)


# -- vcs discover --bag ----------------------------------------------------------------------


def test_discover_reads_a_bag(tmp_path, capsys, monkeypatch):
    # The bag is what is tested here, not the maps: a short training keeps the test short.
    short = functools.partial(cli.DiscoverSettings, max_epochs=30)
    monkeypatch.setattr(cli, "DiscoverSettings", short)
    s = sample(demo_scene("disk", obstacles=False), 150, seed=0, progress=False)
    bag = RosBag(tmp_path, "sqlite3")
    for i, (picture, q) in enumerate(zip(s.images, s.q, strict=True)):
        bag.image(T0 + i * 100 * MS, picture)
        bag.joint_state(T0 + i * 100 * MS + 3 * MS, ["y", "x"], q[::-1])
    bag.image(T0 + 150 * 100 * MS, s.images[0])  # after the last joint state: dropped
    out = tmp_path / "bag.vcs"
    args = ["discover", "--bag", str(bag.close()), "--image-topic", IMAGE_TOPIC]
    args += ["--joint-topic", JOINT_TOPIC, "--joints", "x,y", "--max-lag", "0.01"]
    assert main([*args, "--out", str(out), "--dof", "2", "--quiet"]) == 0
    printed = capsys.readouterr().out
    assert "151 frames on /camera/image_raw: 150 paired with /joint_states within 0.01 s" in printed
    assert "1 dropped" in printed
    irep = vcs.IRepresentation.load(out)
    assert irep.joint_names == ("x", "y") and irep.n_sightings == 150
    np.testing.assert_array_equal(irep.q, s.q)


def test_discover_leaves_out_the_joints_a_bag_holds_still(tmp_path, capsys, monkeypatch):
    """A JointState that lists seven joints of which two move: without --joints, vcs discover
    leaves out the five held ones, naming them in one line, and the joint report speaks of
    the two it kept only; discover itself refuses still joints, naming them."""
    short = functools.partial(cli.DiscoverSettings, max_epochs=30)
    monkeypatch.setattr(cli, "DiscoverSettings", short)
    s = sample(demo_scene("disk", obstacles=False), 150, seed=0, progress=False)
    names = ["j1", "x", "j3", "y", "j5", "j6", "j7"]
    held = {"j1": 0.0, "j3": 1.5707963, "j5": -0.25, "j6": 0.0, "j7": 0.04}
    bag = RosBag(tmp_path, "sqlite3")
    for i, (picture, q) in enumerate(zip(s.images, s.q, strict=True)):
        bag.image(T0 + i * 100 * MS, picture)
        values = [held.get(n, 0.0) for n in names]
        values[1], values[3] = q
        bag.joint_state(T0 + i * 100 * MS + 3 * MS, names, values)
    out = tmp_path / "bag.vcs"
    args = ["discover", "--bag", str(bag.close()), "--image-topic", IMAGE_TOPIC]
    args += ["--joint-topic", JOINT_TOPIC, "--out", str(out), "--dof", "2", "--quiet"]
    assert main(args) == 0
    printed = capsys.readouterr()
    said = "left out 5 joint(s) that never move in the commands: j1, j3, j5, j6, j7"
    assert said in printed.err
    assert "the i-representation holds x, y" in printed.err
    assert not any(n in printed.out for n in held)  # the joint report names x and y only
    irep = vcs.IRepresentation.load(out)
    assert irep.joint_names == ("x", "y")
    np.testing.assert_array_equal(irep.q, s.q)
    with pytest.raises(vcs.InputError, match=r"2 of the 3 joints never move.*j3 \(always 1\.5"):
        vcs.discover(
            s.images,
            np.column_stack([s.q[:, 0], np.zeros(150), np.full(150, 1.5)]),
            joint_names=["x", "j2", "j3"],
            progress=False,
        )


def test_discover_bag_options_are_checked(tmp_path, capsys):
    path = RosBag(tmp_path, "ros1")
    path.image(T0, np.zeros((8, 8, 3), np.uint8))
    path.joint_state(T0, ["x"], [0.0])
    bag = str(path.close())
    topics = ["--image-topic", IMAGE_TOPIC, "--joint-topic", JOINT_TOPIC]
    cases = [
        (["--bag", bag, *topics, "--images", "frames", "--q", "q.csv"], "--bag replaces"),
        (["--bag", bag, "--image-topic", IMAGE_TOPIC], "--bag needs --joint-topic"),
        (["--images", "frames", "--q", "q.csv", "--max-lag", "0.1"], "--max-lag goes with --bag"),
        ([], "give the sightings as --images"),
        (["--bag", str(tmp_path / "none.bag"), *topics], "none.bag does not exist"),
        (
            ["--bag", bag, "--image-topic", "/nope", "--joint-topic", JOINT_TOPIC],
            "no topic '/nope'",
        ),
        (["--bag", bag, *topics, "--joints", " , "], "--joints needs joint names"),
    ]
    for extra, message in cases:
        assert main(["discover", *extra, "--out", str(tmp_path / "x.vcs")]) == EXIT_BAD_INPUT
        err = capsys.readouterr().err
        assert err.startswith("vcs: error: ") and message in err and err.count("\n") == 1, err
