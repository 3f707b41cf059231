"""The chunked, memory-mapped sighting store: round trips, babbling into it exactly as
vcs.world.sample does, resuming after an interruption, and refusing damaged folders."""

from __future__ import annotations

import json
import subprocess
import sys
import textwrap

import numpy as np
import psutil
import pytest
from kill_store_rewrites import kill_rewrites

from vcs.errors import FileFormatError, InputError
from vcs.io.store import STORE_VERSION, SightingStore
from vcs.io.store_journal import JOURNAL, save_undo
from vcs.sense.segmentation import BackgroundSubtractor
from vcs.space.approx_knn import approximate_knn
from vcs.world import Scene, Sightings, demo_scene, sample
from vcs.world.sampling import sample_to_store


@pytest.fixture(scope="module")
def scene():
    # Sensor noise on, so that reproducing sample() needs the noise generator's exact state.
    return demo_scene("arm3", noise_std=3.0)


@pytest.fixture(scope="module")
def reference(scene):
    return sample(scene, 50, seed=1, progress=False)


def _small(folder, n=10, masks=False):
    return SightingStore.create(
        folder, n, (8, 6, 3), 2, joint_names=("a", "b"), camera_names=("cam",), masks=masks
    )


def _chunk(rng, b, shape=(8, 6, 3)):
    return rng.integers(0, 256, (b, *shape), dtype=np.uint8), rng.standard_normal((b, 2))


def test_round_trip(tmp_path):
    rng = np.random.default_rng(0)
    store = _small(tmp_path / "s")
    assert len(store) == 10 and store.complete == 0 and store.mode == "r+"
    imgs, q = _chunk(rng, 10)
    store.write(0, imgs[:6], q[:6])
    assert store.complete == 6
    store.write(6, imgs[6:], q[6:])
    store.close()
    back = SightingStore.open(tmp_path / "s")
    assert isinstance(back.images, np.memmap) and isinstance(back.q, np.memmap)
    assert back.mode == "r" and not back.images.flags.writeable
    assert len(back) == 10 and back.complete == 10 and back.masks is None
    assert back.image_shape == (8, 6, 3) and back.n_dof == 2
    assert back.joint_names == ("a", "b") and back.camera_names == ("cam",)
    np.testing.assert_array_equal(back.images, imgs)
    np.testing.assert_array_equal(back.q, q)
    part = back.to_sightings(slice(2, 5))
    assert isinstance(part, Sightings) and len(part) == 3
    assert type(part.images) is np.ndarray and part.images.flags.writeable  # a copy
    np.testing.assert_array_equal(part.images, imgs[2:5])
    np.testing.assert_array_equal(back.to_sightings([7, 1]).q, q[[7, 1]])
    np.testing.assert_array_equal(back.to_sightings().images, imgs)
    # No temporary files left from the atomic meta.json updates.
    assert sorted(p.name for p in (tmp_path / "s").iterdir()) == [
        "images.npy",
        "meta.json",
        "q.npy",
    ]


def test_write_rules(tmp_path):
    rng = np.random.default_rng(1)
    store = _small(tmp_path / "s", masks=True)
    imgs, q = _chunk(rng, 10)
    masks = rng.random((10, 8, 6)) > 0.5
    with pytest.raises(InputError, match="without gaps"):
        store.write(3, imgs[:2], q[:2], masks[:2])
    with pytest.raises(InputError, match="keeps masks"):
        store.write(0, imgs[:2], q[:2])
    with pytest.raises(InputError, match="uint8"):
        store.write(0, imgs[:2].astype(np.float32), q[:2], masks[:2])
    with pytest.raises(InputError, match="q must have shape"):
        store.write(0, imgs[:2], q[:3], masks[:2])
    with pytest.raises(InputError, match="finite"):
        store.write(0, imgs[:1], [[np.nan, 0.0]], masks[:1])
    store.write(0, imgs[:4], q[:4], masks[:4])
    # Packed masks are taken as they are.
    from vcs.sense.masks import pack_masks

    store.write(4, imgs[4:10], q[4:10], pack_masks(masks[4:10]))
    with pytest.raises(InputError, match="past"):
        store.write(8, imgs[:4], q[:4], masks[:4])
    # Rewriting complete rows is allowed and does not shrink complete.
    store.write(0, imgs[:1][::-1], q[:1], masks[:1])
    assert store.complete == 10
    np.testing.assert_array_equal(store.silhouettes(), masks)
    np.testing.assert_array_equal(store.silhouettes([3]), masks[3:4])
    ro = SightingStore.open(tmp_path / "s")
    with pytest.raises(InputError, match="read-only"):
        ro.write(0, imgs[:1], q[:1], masks[:1])
    plain = _small(tmp_path / "p")
    with pytest.raises(InputError, match="no masks"):
        plain.write(0, imgs[:1], q[:1], masks[:1])
    plain.write(0, imgs[:3], q[:3])
    with pytest.raises(InputError, match="complete rows"):
        plain.to_sightings([2, 3])
    with pytest.raises(InputError, match="complete rows"):
        plain.to_sightings(slice(0, 5))
    with pytest.raises(InputError, match="no masks"):
        plain.silhouettes()


def test_create_refuses_bad_arguments_and_existing_stores(tmp_path):
    _small(tmp_path / "s")
    with pytest.raises(FileExistsError):
        _small(tmp_path / "s")
    with pytest.raises(InputError, match="n must"):
        SightingStore.create(tmp_path / "x", 0, (8, 8, 3), 2)
    with pytest.raises(InputError, match="image_shape"):
        SightingStore.create(tmp_path / "x", 5, (8, 8), 2)
    with pytest.raises(InputError, match="joint_names"):
        SightingStore.create(tmp_path / "x", 5, (8, 8, 3), 2, joint_names=("a",))
    with pytest.raises(InputError, match="cameras"):
        SightingStore.create(tmp_path / "x", 5, (3, 8, 8, 3), 2, camera_names=("a", "b"))
    with pytest.raises(FileNotFoundError):
        SightingStore.open(tmp_path / "x")


def test_sample_to_store_equals_sample(tmp_path, scene, reference):
    store = sample_to_store(scene, 50, tmp_path / "s", seed=1, chunk=16, progress=False)
    assert store.complete == 50 and store.mode == "r"
    np.testing.assert_array_equal(store.images, reference.images)
    np.testing.assert_array_equal(store.q, reference.q)
    assert store.to_sightings().joint_names == reference.joint_names
    assert store.camera_names == reference.camera_names
    # The approximate k-NN reads the store's memmap as it would the in-memory images.
    a = approximate_knn(store.images, 5)
    b = approximate_knn(reference.images, 5)
    np.testing.assert_array_equal(a[0], b[0])
    np.testing.assert_array_equal(a[1], b[1])
    # Called again on a finished store: nothing to do, same content.
    again = sample_to_store(scene, 50, tmp_path / "s", seed=1, chunk=16, progress=False)
    np.testing.assert_array_equal(again.images, reference.images)


def test_masks_are_discovers_segmentation(tmp_path, scene, reference):
    store = sample_to_store(scene, 50, tmp_path / "m", seed=1, chunk=32, progress=False, masks=True)
    sub = BackgroundSubtractor(threshold=40.0, min_area=4).fit(scene.background())
    want = sub.transform(reference.images)
    assert store.masks is not None and store.masks.shape == (50, 64)
    np.testing.assert_array_equal(store.silhouettes(), want)
    assert want.any(axis=(1, 2)).all()  # every sighting shows the arm


def test_several_cameras(tmp_path):
    robot = demo_scene("scara").robot
    scene = Scene(robot, cameras=[robot.ceiling_camera(), robot.side_camera()], noise_std=2.0)
    ref = sample(scene, 6, seed=3, progress=False)
    store = sample_to_store(scene, 6, tmp_path / "s", seed=3, chunk=4, progress=False, masks=True)
    assert store.image_shape == ref.images.shape[1:] and store.camera_names == ("ceiling", "side")
    np.testing.assert_array_equal(store.images, ref.images)
    np.testing.assert_array_equal(store.to_sightings().view("side"), ref.view("side"))
    assert store.masks.shape[:2] == (6, 2)
    sil = store.silhouettes()
    assert sil.shape == (6, 2, *ref.images.shape[2:4])
    side = BackgroundSubtractor(threshold=40.0, min_area=4).fit(scene.background()[1])
    np.testing.assert_array_equal(sil[:, 1], side.transform(ref.images[:, 1]))


class _Stop(Exception):
    pass


def test_resume_after_an_interrupted_chunk_callback(tmp_path, scene, reference):
    seen = []

    def stop_after_two(store):
        seen.append(store.complete)
        if len(seen) == 2:
            raise _Stop

    with pytest.raises(_Stop):
        sample_to_store(
            scene, 50, tmp_path / "s", seed=1, chunk=16, progress=False, on_chunk=stop_after_two
        )
    assert seen == [16, 32]
    assert SightingStore.open(tmp_path / "s").complete == 32
    store = sample_to_store(
        scene,
        50,
        tmp_path / "s",
        seed=1,
        chunk=16,
        progress=False,
        on_chunk=lambda s: seen.append(s.complete),
    )
    assert seen[2:] == [48, 50]
    np.testing.assert_array_equal(store.images, reference.images)
    np.testing.assert_array_equal(store.q, reference.q)


def test_resume_after_a_crash_inside_a_chunk(tmp_path, scene, reference, monkeypatch):
    calls = {"n": 0}
    observe = Scene.observe

    def crashing(self, *args, **kwargs):
        calls["n"] += 1
        if calls["n"] == 41:  # row 40, inside the third chunk of 16
            raise _Stop
        return observe(self, *args, **kwargs)

    monkeypatch.setattr(Scene, "observe", crashing)
    with pytest.raises(_Stop):
        sample_to_store(scene, 50, tmp_path / "s", seed=1, chunk=16, progress=False)
    monkeypatch.setattr(Scene, "observe", observe)
    # The meta claims only the committed chunks, not the rows rendered before the crash.
    half = SightingStore.open(tmp_path / "s")
    assert half.complete == 32
    np.testing.assert_array_equal(half.images[:32], reference.images[:32])
    store = sample_to_store(scene, 50, tmp_path / "s", seed=1, chunk=16, progress=False)
    np.testing.assert_array_equal(store.images, reference.images)
    # A different chunk size on resume changes nothing either.
    with pytest.raises(_Stop):
        monkeypatch.setattr(Scene, "observe", crashing)
        calls["n"] = 0
        sample_to_store(scene, 50, tmp_path / "t", seed=1, chunk=16, progress=False)
    monkeypatch.setattr(Scene, "observe", observe)
    store = sample_to_store(scene, 50, tmp_path / "t", seed=1, chunk=7, progress=False)
    np.testing.assert_array_equal(store.images, reference.images)


def test_resume_refuses_other_sightings(tmp_path, scene):
    folder = tmp_path / "s"
    with pytest.raises(_Stop):
        sample_to_store(
            scene, 20, folder, seed=1, chunk=8, progress=False, on_chunk=lambda s: _raise()
        )
    with pytest.raises(InputError, match="other sightings"):
        sample_to_store(scene, 20, folder, seed=2, chunk=8, progress=False)
    with pytest.raises(InputError, match="other sightings"):
        sample_to_store(scene, 30, folder, seed=1, chunk=8, progress=False)
    with pytest.raises(InputError, match="other sightings"):
        sample_to_store(demo_scene("arm2"), 20, folder, seed=1, chunk=8, progress=False)
    _small(tmp_path / "hand")
    with pytest.raises(InputError, match="other sightings"):
        sample_to_store(scene, 10, tmp_path / "hand", progress=False)
    with pytest.raises(InputError, match="chunk"):
        sample_to_store(scene, 10, tmp_path / "z", chunk=0, progress=False)


def test_an_empty_store_of_the_same_layout_is_filled(tmp_path, scene, reference):
    # What a crash between creating the files and recording the recipe leaves behind.
    SightingStore.create(
        tmp_path / "s",
        50,
        scene.image_shape,
        scene.robot.n_dof,
        joint_names=scene.robot.joint_names,
        camera_names=scene.camera_names,
    )
    store = sample_to_store(scene, 50, tmp_path / "s", seed=1, chunk=16, progress=False)
    np.testing.assert_array_equal(store.images, reference.images)
    assert store.sampling["seed"] == 1


def _raise():
    raise _Stop


def _edit_meta(folder, **changes):
    path = folder / "meta.json"
    meta = json.loads(path.read_text())
    meta.update(changes)
    path.write_text(json.dumps(meta))


@pytest.mark.parametrize(
    ("changes", "match"),
    [
        ({"format": "something-else"}, "not a vcs sighting store"),
        ({"version": STORE_VERSION + 1}, "version"),
        ({"complete": 11}, "complete"),
        ({"n": 12}, "images.npy: holds"),
        ({"image_shape": [6, 8, 3]}, "images.npy: holds"),
        ({"n_dof": 3, "joint_names": ["a", "b", "c"]}, "q.npy: holds"),
        ({"joint_names": ["a"]}, "joint_names"),
        ({"mask_words": 1}, "the arrays are .*masks"),
        ({"mask_words": 7}, "mask_words"),
        ({"camera_names": ["a", "a"]}, "camera_names"),
    ],
)
def test_inconsistent_meta_is_refused(tmp_path, changes, match):
    _small(tmp_path / "s")
    _edit_meta(tmp_path / "s", **changes)
    with pytest.raises(FileFormatError, match=match):
        SightingStore.open(tmp_path / "s")


def test_damaged_files_are_refused(tmp_path):
    folder = tmp_path / "s"
    _small(folder)
    meta = folder / "meta.json"
    good = meta.read_text()
    meta.write_text(good[: len(good) // 2])
    with pytest.raises(FileFormatError, match="JSON"):
        SightingStore.open(folder)
    meta.write_text(json.dumps({k: v for k, v in json.loads(good).items() if k != "n_dof"}))
    with pytest.raises(FileFormatError, match="lacks"):
        SightingStore.open(folder)
    meta.write_text(good)
    # A q.npy of the wrong shape, and one of the wrong dtype.
    np.save(folder / "q.npy", np.zeros((10, 3)))
    with pytest.raises(FileFormatError, match="q.npy: holds"):
        SightingStore.open(folder)
    np.save(folder / "q.npy", np.zeros((10, 2), np.float32))
    with pytest.raises(FileFormatError, match="float32"):
        SightingStore.open(folder)
    np.save(folder / "q.npy", np.asfortranarray(np.zeros((10, 2))))
    with pytest.raises(FileFormatError, match="Fortran"):
        SightingStore.open(folder)
    np.save(folder / "q.npy", np.zeros((10, 2)))
    SightingStore.open(folder)
    # A truncated images.npy, and one that is not a .npy at all.
    images = folder / "images.npy"
    data = images.read_bytes()
    images.write_bytes(data[: len(data) - 100])
    with pytest.raises(FileFormatError, match="truncated"):
        SightingStore.open(folder)
    images.write_bytes(b"not an npy file at all" * 10)
    with pytest.raises(FileFormatError, match="not a readable .npy"):
        SightingStore.open(folder)
    (folder / "images.npy").unlink()
    with pytest.raises(FileFormatError, match="missing"):
        SightingStore.open(folder)


def test_opening_a_large_store_reads_nothing(tmp_path):
    n = 20000
    store = SightingStore.create(tmp_path / "big", n, (64, 64, 3), 2)
    rng = np.random.default_rng(2)
    first = rng.integers(0, 256, (100, 64, 64, 3), dtype=np.uint8)
    store.write(0, first, np.zeros((100, 2)))
    store.close()
    del store
    proc = psutil.Process()
    before = proc.memory_info().rss
    big = SightingStore.open(tmp_path / "big")
    assert isinstance(big.images, np.memmap) and isinstance(big.q, np.memmap)
    assert big.images.shape == (n, 64, 64, 3)  # 245 MB of pixels...
    assert proc.memory_info().rss - before < 32 << 20  # ...not read by opening
    np.testing.assert_array_equal(big.images[:100], first)
    assert big.complete == 100


# -- checksums and files from strangers --------------------------------------------------


@pytest.fixture()
def small_blocks(monkeypatch):
    """Blocks of 3 rows of 8x6 images, so that a 10-row store has four."""
    from vcs.io import store_checksums

    monkeypatch.setattr(store_checksums, "_BLOCK_BYTES", 3 * 8 * 6 * 3)


def _flip(path, offset_from_end):
    data = bytearray(path.read_bytes())
    data[-offset_from_end] ^= 0x01
    path.write_bytes(bytes(data))


def test_a_flipped_byte_is_found_in_the_block_that_holds_it(tmp_path, small_blocks):
    rng = np.random.default_rng(3)
    store = _small(tmp_path / "s", masks=True)
    imgs, q = _chunk(rng, 10)
    store.write(0, imgs[:7], q[:7], np.zeros((7, 8, 6), bool))
    store.write(7, imgs[7:], q[7:], np.ones((3, 8, 6), bool))
    store.close()
    assert json.loads((tmp_path / "s" / "meta.json").read_text())["checksums"]["block_rows"] == 3
    _flip(tmp_path / "s" / "images.npy", 1)  # the last pixel of row 9, in block 3
    back = SightingStore.open(tmp_path / "s")
    assert back.verified
    np.testing.assert_array_equal(back.to_sightings(slice(0, 9)).images, imgs[:9])
    with pytest.raises(FileFormatError, match=r"images.npy: rows 9..9 do not match"):
        back.to_sightings([9])
    with pytest.raises(FileFormatError, match="images.npy"):
        back.verify()
    _flip(tmp_path / "s" / "images.npy", 1)
    _flip(tmp_path / "s" / "masks.npy", 8 * 5)  # a word of row 5, block 1
    back = SightingStore.open(tmp_path / "s")
    assert back.to_sightings().images.shape == (10, 8, 6, 3)
    with pytest.raises(FileFormatError, match=r"masks.npy: rows 3..5 do not match"):
        back.silhouettes(slice(4, 6))


def test_rewritten_rows_keep_their_checksums_right(tmp_path, small_blocks):
    rng = np.random.default_rng(4)
    store = _small(tmp_path / "s")
    imgs, q = _chunk(rng, 10)
    store.write(0, imgs[:5], q[:5])
    store.write(2, imgs[2:8], q[2:8])  # rows 2..4 again, and a block begun before
    imgs2, q2 = _chunk(rng, 2)
    store.write(4, imgs2, q2)
    store.close()
    imgs[4:6], q[4:6] = imgs2, q2
    back = SightingStore.open(tmp_path / "s")
    back.verify()
    np.testing.assert_array_equal(back.to_sightings().images, imgs[:8])
    np.testing.assert_array_equal(back.to_sightings().q, q[:8])


def test_a_changed_field_of_meta_json_is_found_by_its_checksum(tmp_path):
    store = _small(tmp_path / "s")
    store.close()
    _edit_meta(tmp_path / "s", joint_names=["a", "c"])  # consistent, but not what was written
    with pytest.raises(FileFormatError, match="meta.json: does not match its checksum"):
        SightingStore.open(tmp_path / "s")


def test_a_version_1_store_is_read_unverified_and_upgraded_by_a_write(tmp_path, small_blocks):
    rng = np.random.default_rng(5)
    store = _small(tmp_path / "s")
    imgs, q = _chunk(rng, 10)
    store.write(0, imgs[:6], q[:6])
    store.close()
    meta = json.loads((tmp_path / "s" / "meta.json").read_text())
    del meta["checksums"], meta["meta_crc32"]
    (tmp_path / "s" / "meta.json").write_text(json.dumps({**meta, "version": 1}))
    old = SightingStore.open(tmp_path / "s", "r+")
    assert not old.verified
    np.testing.assert_array_equal(old.to_sightings().images, imgs[:6])
    old.write(6, imgs[6:], q[6:])
    old.close()
    meta = json.loads((tmp_path / "s" / "meta.json").read_text())
    assert meta["version"] == STORE_VERSION == 2 and len(meta["checksums"]["images"]) == 4
    new = SightingStore.open(tmp_path / "s")
    assert new.verified
    new.verify()


def _version_1_store(folder, rng):
    """A store as vcs wrote it before checksums: six of ten rows written, version 1."""
    store = _small(folder)
    imgs, q = _chunk(rng, 10)
    store.write(0, imgs[:6], q[:6])
    store.close()
    meta = json.loads((folder / "meta.json").read_text())
    del meta["checksums"], meta["meta_crc32"]
    (folder / "meta.json").write_text(json.dumps({**meta, "version": 1}))
    return imgs, q


def test_a_version_1_store_holding_nan_is_a_damaged_file(tmp_path):
    """write() never stores a NaN, so one in q.npy is damage (no checksum says so in a
    version-1 store): FileFormatError naming the file and the row, not the InputError that
    Sightings raises for a caller's NaN; and a write does not bless it with checksums."""
    rng = np.random.default_rng(7)
    folder = tmp_path / "s"
    imgs, _ = _version_1_store(folder, rng)
    q = np.load(folder / "q.npy", mmap_mode="r+")
    q[4, 1] = np.nan
    q.flush()
    del q
    old = SightingStore.open(folder)
    with pytest.raises(FileFormatError, match=r"s/q.npy: row 4 of q is \[.*nan\], not finite") as e:
        old.to_sightings()
    assert not isinstance(e.value, InputError)
    np.testing.assert_array_equal(old.to_sightings(slice(0, 4)).images, imgs[:4])  # rows before
    with pytest.raises(FileFormatError, match="row 4 of q"):
        old.to_sightings([5, 4])
    old.close()
    rw = SightingStore.open(folder, "r+")
    with pytest.raises(FileFormatError, match="row 4 of q"):
        rw.write(6, imgs[6:], rng.standard_normal((4, 2)))
    rw.close()
    assert json.loads((folder / "meta.json").read_text())["version"] == 1


def test_sizes_that_overflow_int64_are_refused(tmp_path):
    """n * H * W * 3 of a store claiming 2**62 rows wraps around in numpy's int64; the check
    is done in Python integers."""
    from vcs.io.store_meta import meta_crc32

    store = _small(tmp_path / "s")
    store.close()
    meta = json.loads((tmp_path / "s" / "meta.json").read_text())
    meta["n"] = 2**62
    meta["meta_crc32"] = meta_crc32(meta)
    (tmp_path / "s" / "meta.json").write_text(json.dumps(meta))
    for name in ("images.npy", "q.npy"):
        path = tmp_path / "s" / name
        data = path.read_bytes()
        path.write_bytes(data.replace(b"(10,", b"(4611686018427387904,".ljust(5), 1)[: len(data)])
    with pytest.raises(FileFormatError, match="truncated"):
        SightingStore.open(tmp_path / "s")


def test_a_file_in_place_of_the_folder_or_of_an_array_is_refused(tmp_path):
    store = _small(tmp_path / "s")
    store.close()
    (tmp_path / "f").write_text("{}")
    with pytest.raises(FileFormatError, match="is a file, not a sighting store"):
        SightingStore.open(tmp_path / "f")
    (tmp_path / "s" / "q.npy").unlink()
    (tmp_path / "s" / "q.npy").mkdir()
    with pytest.raises(FileFormatError, match="q.npy: is a folder"):
        SightingStore.open(tmp_path / "s")


# -- rewrites of committed rows cut short (issue 37) --------------------------------------


def _rewritten_but_not_committed(folder, old, new):
    """A store holding ``old``, whose rewrite with ``new`` stopped after its rows were on
    disk and before the metadata counting them: what a kill at that moment leaves."""
    store = _small(folder)
    store.write(0, *old)
    store._put(0, *new, None)
    store.flush()
    del store


def test_a_rewrite_cut_short_before_its_commit_is_rolled_back(tmp_path):
    rng = np.random.default_rng(0)
    old, new = _chunk(rng, 10), _chunk(rng, 10)
    _rewritten_but_not_committed(tmp_path / "s", old, (new[0][:4], new[1][:4]))
    assert (tmp_path / "s" / JOURNAL).exists()
    back = SightingStore.open(tmp_path / "s")
    back.verify()
    assert np.array_equal(back.images[:], old[0]) and np.array_equal(back.q[:], old[1])
    assert not (tmp_path / "s" / JOURNAL).exists()


def test_a_committed_rewrite_keeps_its_rows_and_drops_its_journal(tmp_path):
    rng = np.random.default_rng(1)
    old, new = _chunk(rng, 10), _chunk(rng, 10)
    store = _small(tmp_path / "s")
    store.write(0, *old)
    stale = json.loads((tmp_path / "s" / "meta.json").read_text())["meta_crc32"]
    store.write(2, new[0][:5], new[1][:5])
    assert not (tmp_path / "s" / JOURNAL).exists()
    # A kill between the commit and the journal's deletion leaves a journal of the old
    # metadata: the rewrite stands.
    save_undo(tmp_path / "s", stale, 2, {"images": old[0][2:7], "q": old[1][2:7]})
    store.close()
    back = SightingStore.open(tmp_path / "s")
    back.verify()
    assert np.array_equal(back.images[2:7], new[0][:5]) and np.array_equal(back.q[:2], old[1][:2])
    assert not (tmp_path / "s" / JOURNAL).exists()


def test_a_damaged_journal_is_named(tmp_path):
    rng = np.random.default_rng(2)
    old, new = _chunk(rng, 10), _chunk(rng, 10)
    _rewritten_but_not_committed(tmp_path / "s", old, (new[0][:4], new[1][:4]))
    journal = tmp_path / "s" / JOURNAL
    raw = bytearray(journal.read_bytes())
    raw[len(raw) // 2] ^= 0xFF
    journal.write_bytes(bytes(raw))
    with pytest.raises(FileFormatError, match="undo journal|rewrite-undo"):
        SightingStore.open(tmp_path / "s")


def test_rewrites_killed_at_random_moments_leave_the_store_whole(tmp_path):
    report = kill_rewrites(tmp_path / "s", rounds=6, seed=3)
    assert report.lost == 0 and report.intact == 6, report.line()


def test_rows_that_would_not_fit_in_memory_are_refused_with_the_slice_that_would(tmp_path):
    """A consistent store larger than memory: to_sightings() asked for all of it and ended in
    numpy's MemoryError at 5 GB. In a child whose address space leaves ~300 MB, a 190 MB store
    is refused whole, named with the slice that fits, and that slice reads right."""
    n, shape = 16_000, (64, 64, 3)
    store = SightingStore.create(
        tmp_path / "s", n, shape, n_dof=2, joint_names=("a", "b"), camera_names=("cam",)
    )
    rng = np.random.default_rng(0)
    for start in range(0, n, 4000):
        store.write(start, rng.integers(0, 256, (4000, *shape), np.uint8), rng.random((4000, 2)))
    store.close()
    script = textwrap.dedent(
        f"""
        import resource, numpy as np, vcs
        from vcs.io.store import SightingStore
        with open("/proc/self/statm") as fh:
            size = int(fh.read().split()[0]) * resource.getpagesize()
        resource.setrlimit(resource.RLIMIT_AS, (size + (300 << 20), resource.RLIM_INFINITY))
        store = SightingStore.open({str(tmp_path / "s")!r})
        try:
            store.to_sightings()
        except vcs.TooLargeError as exc:
            print("refused:", exc)
        part = store.to_sightings(slice(15_990, 16_000))
        print("rows", len(part), int(part.images.sum() % 1000003))
        """
    )
    out = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True)
    assert out.returncode == 0, out.stderr[-2000:]
    refused, rows = out.stdout.strip().splitlines()
    assert refused.startswith("refused: 16000 rows of ") and "read them in slices of" in refused
    back = SightingStore.open(tmp_path / "s")
    assert rows == f"rows 10 {int(back.images[15_990:].sum() % 1000003)}"
