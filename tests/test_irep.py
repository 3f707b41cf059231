"""The i-representation: algorithm 1 end to end, and its file format."""

from __future__ import annotations

import io
import json
import pickle
import zipfile

import numpy as np
import pytest

from vcs import _core
from vcs.errors import FileFormatError, InputError, NotFittedError
from vcs.irep import DiscoverSettings, discover, refit
from vcs.irep.file_format import FORMAT_VERSION
from vcs.irep.representation import IRepresentation
from vcs.maps.sensorimotor import SensorimotorMap
from vcs.sense.features import preprocess_images
from vcs.space.isomap import Isomap
from vcs.world import demo_scene, sample


@pytest.fixture(scope="module")
def scene():
    return demo_scene("disk", obstacles=False)


@pytest.fixture(scope="module")
def sightings(scene):
    return sample(scene, 800, seed=0, progress=False)


@pytest.fixture(scope="module")
def irep(sightings):
    return discover(
        sightings.images, sightings.q, progress=False, joint_names=sightings.joint_names
    )


@pytest.fixture(scope="module")
def probes(scene):
    s = sample(scene, 20, seed=5, progress=False)
    noise = np.random.default_rng(0).integers(0, 256, size=(1, 64, 64, 3), dtype=np.uint8)
    return np.concatenate([s.images, noise, scene.background()[None]])


@pytest.fixture()
def saved(irep, tmp_path):
    return irep.save(tmp_path / "disk.vcs")


def test_discover_builds_the_i_representation(irep, sightings, scene):
    assert irep.dof == 2
    assert irep.v.shape == (800, 2) and irep.n_fitted == 800
    assert irep.joint_names == ("x", "y")
    assert irep.images.shape == (800, 64, 64, 3) and irep.masks.shape == (800, 64, 64)
    assert irep.graph.n_nodes == 800
    assert irep.residual_variance.shape == (6,) and "twonn" in irep.dof_evidence
    assert irep.settings == DiscoverSettings()  # the defaults, recorded
    # The masks are the robot: they agree with the renderer's ground truth.
    truth = np.stack([scene.robot_mask(q, conservative=False) for q in sightings.q[:50]])
    iou = (irep.masks[:50] & truth).sum() / (irep.masks[:50] | truth).sum()
    assert iou > 0.7
    # The VCS is the disk's plane: v is an (almost) affine function of q.
    A = np.column_stack([sightings.q, np.ones(800)])
    fit = A @ np.linalg.lstsq(A, irep.v, rcond=None)[0]
    assert np.sum((fit - irep.v) ** 2) / np.sum((irep.v - irep.v.mean(0)) ** 2) < 0.05


def test_maps_are_accurate_in_q_units(irep, scene):
    span = scene.robot.joint_limits[:, 1] - scene.robot.joint_limits[:, 0]
    assert np.all(irep.inverse_map.validation_rmse_ < 0.02 * span)
    # f and f^-1 are inverse to each other on the sightings.
    q_back = irep.inverse(irep.forward(irep.q))
    assert np.sqrt(np.mean((q_back - irep.q) ** 2)) < 0.03 * span.mean()
    assert irep.forward(irep.q[0]).shape == (2,) and irep.inverse(irep.v[0]).shape == (2,)


def test_dof_can_be_given(sightings):
    rep = discover(sightings.images[:200], sightings.q[:200], dof=3, progress=False, max_epochs=20)
    assert rep.dof == 3 and rep.v.shape == (200, 3)
    assert "given" in rep.dof_evidence


def test_round_trip_gives_identical_queries(irep, saved, probes):
    back = IRepresentation.load(saved)
    a, b = irep.query_many(probes), back.query_many(probes)
    for field in ("v", "q", "residual", "known", "neighbours", "weights"):
        np.testing.assert_array_equal(getattr(a, field), getattr(b, field), err_msg=field)
    assert not b.known[-1] and not b.known[-2]
    np.testing.assert_array_equal(back.images, irep.images)
    np.testing.assert_array_equal(back.masks, irep.masks)
    np.testing.assert_array_equal(back.graph.indices, irep.graph.indices)
    np.testing.assert_array_equal(back.forward(irep.q), irep.forward(irep.q))
    assert back.joint_names == irep.joint_names and back.dof == irep.dof
    r = back.query(probes[0])
    assert r.q.shape == (2,) and r.known


def test_file_is_a_plain_npz(saved):
    with np.load(saved, allow_pickle=False) as data:
        assert data["images"].dtype == np.uint8
        header = json.loads(bytes(data["header"]).decode())
    assert header["format"] == "vcs-irep" and header["version"] == FORMAT_VERSION


def test_save_is_atomic_and_replaces(irep, saved):
    mtime = saved.stat().st_mtime_ns
    irep.save(saved)
    assert saved.stat().st_mtime_ns >= mtime
    assert [p.name for p in saved.parent.iterdir()] == [saved.name]


# --------------------------------------------------------------------------------------------
# Files from strangers.


def _members(path) -> dict[str, bytes]:
    with zipfile.ZipFile(path) as zf:
        return {n: zf.read(n) for n in zf.namelist()}


def _write(path, members: dict[str, bytes]) -> None:
    with zipfile.ZipFile(path, "w") as zf:
        for name, data in members.items():
            zf.writestr(name, data)


def _npy(arr: np.ndarray, allow_pickle: bool = False) -> bytes:
    buf = io.BytesIO()
    np.lib.format.write_array(buf, arr, allow_pickle=allow_pickle)
    return buf.getvalue()


def _header(members) -> dict:
    arr = np.lib.format.read_array(io.BytesIO(members["header.npy"]))
    return json.loads(arr.tobytes().decode())


def _with_header(members, header) -> dict[str, bytes]:
    blob = np.frombuffer(json.dumps(header).encode(), dtype=np.uint8)
    return {**members, "header.npy": _npy(blob)}


@pytest.mark.parametrize("keep", [0.1, 0.5, 0.9, 0.999])
def test_truncated_file_is_refused(saved, keep):
    data = saved.read_bytes()
    saved.write_bytes(data[: int(len(data) * keep)])
    with pytest.raises(FileFormatError, match="truncated or corrupt"):
        IRepresentation.load(saved)


def test_other_version_is_refused(saved):
    members = _members(saved)
    header = _header(members)
    header["version"] = FORMAT_VERSION + 1
    _write(saved, _with_header(members, header))
    with pytest.raises(FileFormatError, match=f"version {FORMAT_VERSION + 1}"):
        IRepresentation.load(saved)


def test_the_fidelity_verdict_is_stored_and_read_back(irep, saved):
    """discover measures joint_fidelity once; the file keeps it, and the distinguishability
    check is recomputed from the stored neighbours to the same verdict."""
    assert irep.fidelity is not None
    back = IRepresentation.load(saved)
    assert back.fidelity is not None
    assert back.fidelity.joints == irep.fidelity.joints
    assert (back.fidelity.dof, back.fidelity.command_dof) == (irep.dof, irep.fidelity.command_dof)
    assert back.fidelity.summary() == irep.fidelity.summary()
    assert len(back.fidelity.distinguishability) == len(irep.fidelity.distinguishability)


def test_a_version_1_file_loads_without_the_fidelity_record(saved):
    members = _members(saved)
    header = _header(members)
    del header["fidelity"]
    header["version"] = 1
    _write(saved, _with_header(members, header))
    back = IRepresentation.load(saved)
    assert back.fidelity is None and back.dof == header["dof"]


@pytest.mark.parametrize(
    "damage",
    [
        lambda f: f.update(joints="all"),
        lambda f: f["joints"][0].update(resolved="yes"),
        lambda f: f["joints"][0].pop("span"),
        lambda f: f.update(dof=[2]),
    ],
)
def test_a_malformed_fidelity_record_is_refused(saved, damage):
    members = _members(saved)
    header = _header(members)
    damage(header["fidelity"])
    _write(saved, _with_header(members, header))
    with pytest.raises(FileFormatError, match="inconsistent i-representation"):
        IRepresentation.load(saved)


def test_pickled_object_is_refused(saved):
    members = _members(saved)
    evil = np.array([{"__reduce__": "os.system"}], dtype=object)
    members["v.npy"] = _npy(evil, allow_pickle=True)
    _write(saved, members)
    with pytest.raises(FileFormatError, match="pickles are refused"):
        IRepresentation.load(saved)


def test_a_pickle_instead_of_a_file_is_refused(saved):
    saved.write_bytes(pickle.dumps({"images": np.zeros(3)}))
    with pytest.raises(FileFormatError, match="not a vcs i-representation"):
        IRepresentation.load(saved)


def test_header_whose_shapes_disagree_is_refused(saved):
    members = _members(saved)
    header = _header(members)
    header["arrays"]["v"]["shape"] = [800, 3]  # the header's dof is 2
    _write(saved, _with_header(members, header))
    with pytest.raises(FileFormatError, match="header declares v"):
        IRepresentation.load(saved)


def test_member_that_disagrees_with_the_header_is_refused(saved):
    members = _members(saved)
    members["q.npy"] = _npy(np.zeros((800, 3)))  # declared (800, 2)
    _write(saved, members)
    with pytest.raises(FileFormatError, match=r"is <f8 \(800, 3\); expected \(800, 2\)"):
        IRepresentation.load(saved)


def test_huge_declared_sizes_are_refused_before_allocation(saved):
    members = _members(saved)
    header = _header(members)
    n = 10**9  # 12 TB of images if anything trusted it
    for spec in header["arrays"].values():
        if spec["shape"] and spec["shape"][0] == 800:
            spec["shape"][0] = n
    header["arrays"]["graph_indptr"]["shape"] = [n + 1]
    _write(saved, _with_header(members, header))
    with pytest.raises(FileFormatError, match="declares"):
        IRepresentation.load(saved)


def test_a_feature_matrix_wider_than_the_images_allow_is_refused_unread(saved):
    """The feature width follows from the image size and the query's blur: a file cannot
    declare (and make the reader allocate) a wider one."""
    members = _members(saved)
    header = _header(members)
    n, d = header["arrays"]["features"]["shape"]
    header["arrays"]["features"]["shape"] = [n, d * 1000]
    _write(saved, _with_header(members, header))
    wide = rf"features as <f4 \({n}, {d * 1000}\).*\({n}, {d}\)"
    with pytest.raises(FileFormatError, match=wide):
        IRepresentation.load(saved)


@pytest.mark.parametrize(
    ("field", "value"),
    [
        ("threshold_in_use", float("nan")),
        ("threshold_in_use", -1.0),
        ("threshold", float("inf")),
        ("residual_scale", 0.0),
        ("reg", -1.0),
        ("n_neighbors", 800),
    ],
)
def test_query_settings_out_of_range_are_refused(saved, field, value):
    members = _members(saved)
    header = _header(members)
    header["querier"][field] = value
    _write(saved, _with_header(members, header))
    with pytest.raises(FileFormatError, match=f"querier.{field}"):
        IRepresentation.load(saved)


@pytest.mark.parametrize(
    ("field", "value", "match"),
    [
        ("blur", -0.5, "blur"),
        ("hidden", [0], "hidden layer width"),
        ("geodesics", "teleport", "geodesics"),
        ("segmentation", {"threshold": -1}, "threshold"),
    ],
)
def test_invalid_settings_are_refused_on_load(saved, field, value, match):
    members = _members(saved)
    header = _header(members)
    header["settings"][field] = value
    _write(saved, _with_header(members, header))
    with pytest.raises(FileFormatError, match=f"invalid settings.*{match}"):
        IRepresentation.load(saved)


def test_members_swapped_for_others_of_their_shape_are_found(saved):
    """q and v are both (800, 2) float64: only the header's checksums tell them apart."""
    members = _members(saved)
    members["q.npy"], members["v.npy"] = members["v.npy"], members["q.npy"]
    _write(saved, members)
    with pytest.raises(FileFormatError, match="member q does not match its checksum"):
        IRepresentation.load(saved)


def test_a_file_without_checksums_still_loads(irep, saved):
    """Files written before the member checksums have none in their header."""
    members = _members(saved)
    header = _header(members)
    for spec in header["arrays"].values():
        del spec["crc32"]
    _write(saved, _with_header(members, header))
    np.testing.assert_array_equal(IRepresentation.load(saved).v, irep.v)


def test_hostile_header_json_is_refused(saved):
    members = _members(saved)
    for text, match in [(b"[" * 100_000, "nested too deeply"), (b"7" * 5000, "not valid JSON")]:
        members["header.npy"] = _npy(np.frombuffer(text, np.uint8))
        _write(saved, members)
        with pytest.raises(FileFormatError, match=match):
            IRepresentation.load(saved)


def test_extra_or_missing_members_are_refused(saved):
    members = _members(saved)
    _write(saved, {**members, "extra.npy": _npy(np.zeros(2))})
    with pytest.raises(FileFormatError, match="do not match the header"):
        IRepresentation.load(saved)
    del members["masks.npy"]
    _write(saved, members)
    with pytest.raises(FileFormatError, match="do not match the header"):
        IRepresentation.load(saved)


def test_out_of_range_graph_is_refused(saved):
    members = _members(saved)
    idx = np.lib.format.read_array(io.BytesIO(members["graph_indices.npy"]))
    idx[0] = 10**6
    members["graph_indices.npy"] = _npy(idx)
    _write(saved, members)
    with pytest.raises(FileFormatError, match="graph_indices"):
        IRepresentation.load(saved)


def test_other_npz_is_refused(saved):
    np.savez(saved.with_suffix(".npz"), a=np.zeros(3))
    with pytest.raises(FileFormatError, match="no header"):
        IRepresentation.load(saved.with_suffix(".npz"))


# --------------------------------------------------------------------------------------------
# Bad input.


def test_bad_q_is_refused(sightings):
    imgs = sightings.images[:100]
    with pytest.raises(InputError, match="one row per image"):
        discover(imgs, sightings.q[:99], progress=False)
    q = sightings.q[:100].copy()
    q[7, 1] = np.nan
    with pytest.raises(InputError, match="row 7"):
        discover(imgs, q, progress=False)


def test_bad_images_are_refused(sightings):
    with pytest.raises(InputError, match="uint8"):
        discover(sightings.images[:50].astype(np.float32), sightings.q[:50], progress=False)
    with pytest.raises(InputError, match=r"\(N, H, W, 3\)"):
        discover(sightings.images[:50, :, :, 0], sightings.q[:50], progress=False)
    with pytest.raises(InputError, match="dof"):
        discover(sightings.images[:50], sightings.q[:50], dof=0, progress=False)
    with pytest.raises(InputError, match="geodesics"):
        discover(sightings.images[:50], sightings.q[:50], geodesics="fmm", progress=False)
    with pytest.raises(InputError, match="disconnected"):
        discover(sightings.images[:50], sightings.q[:50], disconnected="bridge", progress=False)
    for smoothing in (-1.0, float("nan"), "strong"):
        with pytest.raises(InputError, match="smoothing"):
            discover(sightings.images[:50], sightings.q[:50], smoothing=smoothing, progress=False)
    for rate in (0.0, float("inf"), "fast"):
        with pytest.raises(InputError, match="learning_rate"):
            discover(sightings.images[:50], sightings.q[:50], learning_rate=rate, progress=False)


def test_the_smoothed_vcs_is_closer_to_the_disks_plane(irep, sightings):
    """With ``smoothing=0`` the VCS is Isomap's embedding of the preprocessed sightings; the
    tangent smoothing brings it nearer the affine image of q that the disk's VCS should be."""
    raw = discover(sightings.images, sightings.q, smoothing=0, max_epochs=5, progress=False)
    iso = Isomap(n_neighbors=10, n_components=2, geodesics="triangles")
    iso.fit(preprocess_images(sightings.images))
    np.testing.assert_allclose(raw.v, iso.embedding_, atol=1e-6 * np.abs(iso.embedding_).max())

    def affine_residual(v):
        A = np.column_stack([sightings.q, np.ones(len(v))])
        return np.sum((A @ np.linalg.lstsq(A, v, rcond=None)[0] - v) ** 2) / np.sum(
            (v - v.mean(0)) ** 2
        )

    assert affine_residual(irep.v) < 0.5 * affine_residual(raw.v)


def test_sightings_in_two_apart_sets_are_refused_or_connected_on_request(sightings):
    from vcs.errors import DisconnectedGraphError

    # The disk seen only in the left and the right thirds of the room: two separate sets.
    apart = (sightings.q[:, 0] < 0.3) | (sightings.q[:, 0] > 0.7)
    imgs, q = sightings.images[apart], sightings.q[apart]
    with pytest.raises(DisconnectedGraphError, match="disconnected='connect'"):
        discover(imgs, q, dof=2, progress=False, max_epochs=5)
    rep = discover(imgs, q, dof=2, progress=False, max_epochs=5, disconnected="connect")
    assert rep.settings.disconnected == "connect"
    assert np.all(rep.graph.components() == 0) and np.isfinite(rep.v).all()
    with pytest.raises(InputError, match="masks"):
        discover(
            sightings.images[:50],
            sightings.q[:50],
            masks=np.zeros((50, 8, 8), bool),
            progress=False,
        )


def test_bad_map_arguments_are_named(irep):
    with pytest.raises(InputError, match="2 values"):
        irep.forward([0.1, 0.2, 0.3])
    with pytest.raises(InputError, match="dof = 2"):
        irep.inverse([0.1])
    with pytest.raises(NotFittedError):
        SensorimotorMap().predict(np.zeros((1, 2)))


def test_refit_is_explicit(sightings, scene):
    rep = discover(sightings.images[:300], sightings.q[:300], progress=False, max_epochs=50)
    extra = sample(scene, 30, seed=9, progress=False)
    rep.add_sightings(extra.images, extra.q)
    assert rep.n_fitted == 300 and rep.n_sightings == 330
    new = refit(rep, progress=False)
    assert new.n_fitted == 330 and new.v.shape == (330, new.dof)
    assert new.settings == rep.settings
    assert rep.n_fitted == 300  # the old one is untouched
    assert refit(rep, progress=False, dof=1, max_epochs=5).settings.dof == 1


def test_settings_are_checked_and_files_from_before_them_refit_as_built():
    with pytest.raises(InputError, match="unknown discover settings"):
        DiscoverSettings().replace(n_neighbours=5)
    with pytest.raises(InputError, match="hidden"):
        DiscoverSettings(hidden=(64, 0))
    with pytest.raises(InputError, match="segmentation"):
        DiscoverSettings(segmentation="none")  # type: ignore[arg-type]
    s = DiscoverSettings(hidden=[32], segmentation={"threshold": 20})  # type: ignore[arg-type]
    assert s.hidden == (32,) and s.segmentation.threshold == 20 and s.segmentation.min_area == 4
    assert DiscoverSettings.from_dict(s.to_dict()) == s
    # A file from before these settings existed was built without the smoothing and with the
    # maps' old step; its stale keys (progress) are ignored.
    old = DiscoverSettings.from_dict({"n_neighbors": 8, "progress": True})
    assert old.smoothing == 0.0 and old.learning_rate == 3e-3 and old.n_neighbors == 8
    assert old.picture_epochs == 200 and DiscoverSettings().picture_epochs == 300
    with pytest.raises(InputError, match="n_neighbors"):
        DiscoverSettings.from_dict({"n_neighbors": -1})
    with pytest.raises(InputError, match="picture_epochs"):
        DiscoverSettings(picture_epochs=0)


@pytest.mark.parametrize("noise_std", [0.0, 2.0])
def test_discover_makes_each_product_once(monkeypatch, noise_std):
    """One feature computation, one exact k-NN search and one eigendecomposition serve the
    graph, the DOF estimate, the VCS and visual querying, with or without camera noise (which
    makes the DOF estimate read more neighbours)."""
    import sys

    s = sample(
        demo_scene("disk", obstacles=False, noise_std=noise_std), 300, seed=1, progress=False
    )
    calls = {"features": 0, "knn": 0, "knn_query": 0, "classical_mds": 0}

    def counted(key, fn, of=None):
        def wrapper(*args, **kwargs):
            # features of the sightings, not of the noise probes the DOF estimate draws
            calls[key] += of is None or np.shares_memory(args[0], of)
            return fn(*args, **kwargs)

        return wrapper

    for name in ("knn", "knn_query", "classical_mds"):
        monkeypatch.setattr(_core, name, counted(name, getattr(_core, name)))
    # every module that took the feature function by name
    for module in [m for name, m in sys.modules.items() if name.startswith("vcs")]:
        if getattr(module, "preprocess_images", None) is preprocess_images:
            monkeypatch.setattr(
                module, "preprocess_images", counted("features", preprocess_images, s.images)
            )
    rep = discover(s.images, s.q, progress=False, max_epochs=2)
    assert rep.dof == 2
    assert calls == {"features": 1, "knn": 1, "knn_query": 0, "classical_mds": 1}
