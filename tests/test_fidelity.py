"""What the camera sees of each joint (vcs.irep.fidelity), against rendered ground truth."""

from __future__ import annotations

import numpy as np
import pytest

from vcs.errors import DofWarning, InputError
from vcs.irep import discover, joint_fidelity
from vcs.irep.fidelity_report import FidelityReport
from vcs.sense.features import preprocess_images
from vcs.space.dimension import estimate_dof
from vcs.world import demo_scene, sample


@pytest.fixture(scope="module")
def disk():
    scene = demo_scene("disk", obstacles=False)
    s = sample(scene, 600, seed=0, progress=False)
    irep = discover(s.images, s.q, progress=False, max_epochs=100, joint_names=s.joint_names)
    return scene, irep


def _inner_poses(scene, n, margin, seed):
    """Free poses at least ``margin`` of each joint's range inside its limits."""
    lim = scene.robot.joint_limits
    pad = margin * (lim[:, 1] - lim[:, 0])
    poses = scene.free_poses(np.random.default_rng(seed), 4 * n)
    return [q for q in poses if np.all(q - pad > lim[:, 0]) and np.all(q + pad < lim[:, 1])][:n]


def test_leave_one_out_error_is_the_held_out_query_error(disk):
    scene, irep = disk
    report = joint_fidelity(irep, n_probes=300)
    held_out = sample(scene, 300, seed=1, progress=False)
    err = np.sqrt(np.mean((irep.query_many(held_out.images).q - held_out.q) ** 2, axis=0))
    for joint, e in zip(report.joints, err, strict=True):
        assert joint.query_error == pytest.approx(e, rel=0.35)
        assert joint.resolved and joint.query_share < 0.02
    assert report.unresolved == () and report.n_probes == 300
    assert "Every joint is located" in report.summary()


def test_image_change_per_joint_is_what_the_renderer_shows(disk):
    """The local Jacobian fitted on the sightings against central differences of renders."""
    scene, irep = disk
    report = joint_fidelity(irep, n_probes=200)
    poses = _inner_poses(scene, 30, 0.03, seed=3)
    for j, joint in enumerate(report.joints):
        step = np.zeros(2)
        step[j] = 0.02 * joint.span
        ahead = preprocess_images(np.stack([scene.observe(q + step) for q in poses]))
        behind = preprocess_images(np.stack([scene.observe(q - step) for q in poses]))
        per_percent = np.median(np.linalg.norm(ahead - behind, axis=1)) / 4
        assert joint.image_change == pytest.approx(per_percent, rel=0.15)
        # the finest step the sightings tell apart: the neighbour spacing in that unit
        spacing = np.median(irep.querier.knn_distances_[:, 0])
        assert joint.resolution == pytest.approx(spacing / (100 * joint.image_change), rel=1e-9)


def test_a_joint_the_camera_barely_sees_is_reported_unresolved(arm3):
    """The 3-link arm's last joint moves a third of the arm: located at chance, and said so."""
    _, irep = arm3
    report = joint_fidelity(irep, n_probes=300)
    first, last = report.joints[0], report.joints[-1]
    assert not last.resolved and last.name in report.unresolved
    assert last.query_share > 3 * first.query_share
    assert last.resolution > 2 * first.resolution  # each of its pixels moves less
    assert last.name in report.summary() and "--start-q" in report.summary()


def test_a_sighting_located_as_new_is_not_its_own_neighbour(disk):
    _, irep = disk
    vq = irep.querier
    rows = np.arange(0, 600, 37)
    _, _, with_self, _ = vq.locate_features(vq.features_[rows])
    _, _, without, _ = vq.locate_features(vq.features_[rows], exclude=rows)
    np.testing.assert_array_equal(with_self[:, 0], rows)
    assert not np.any(without == rows[:, None]) and without.shape == with_self.shape
    with pytest.raises(InputError, match="one sighting per query"):
        vq.locate_features(vq.features_[rows], exclude=rows[:-1])
    with pytest.raises(InputError, match="n_probes"):
        joint_fidelity(irep, n_probes=0)
    with pytest.raises(InputError, match="tolerance"):
        joint_fidelity(irep, tolerance=0)


def test_the_dof_is_set_against_the_commands(disk):
    """Images and commands disagree in three ways, each said in words: a joint the camera
    does not see, commands of fewer joints than the images show, joints that move together."""
    scene, irep = disk
    assert joint_fidelity(irep).dof_verdict == "DOF 2: one per commanded joint."
    # A third commanded joint that moves nothing in view (a motor behind the camera).
    rng = np.random.default_rng(0)
    q3 = np.column_stack([irep.q, rng.uniform(0.0, 1.0, len(irep.q))])
    unseen = discover(irep.images, q3, progress=False, max_epochs=60, dof=2)
    report = joint_fidelity(unseen, n_probes=200)
    assert report.command_dof == 3 and report.unresolved == ("q2",)
    assert "does not see 1 of those directions" in report.dof_verdict
    assert "q2" in report.dof_verdict
    # The commands of one joint only, for a robot the images show moving in two.
    one = discover(irep.images, irep.q[:, :1], progress=False, max_epochs=30, dof=2)
    report = joint_fidelity(one, n_probes=200)
    assert report.command_dof == 1 and "impossible for a rigid robot" in report.dof_verdict


def test_joints_that_move_together_are_told_apart_from_unseen_ones():
    scene = demo_scene("carrier", obstacles=False)
    s = sample(scene, 1000, seed=0, progress=False)
    irep = discover(s.images, s.q, progress=False, max_epochs=30, dof=2)
    report = joint_fidelity(irep, n_probes=200)
    assert len(report.joints) == 4 and report.command_dof == 2
    assert "move in 2 independent directions" in report.dof_verdict
    assert "the images show all of them" in report.dof_verdict


def test_a_moving_part_nobody_commands_raises_a_warning_and_the_commands_bound_the_dof(disk):
    """The disk's two coordinates drawn, but only the first given as a command: the images
    read 2, a rigid robot moved by one command cannot show more than 1, and discover says
    so (a warning, the verdict) instead of building a VCS the commands cannot span."""
    _, irep = disk
    with pytest.warns(DofWarning, match="images read 2.*move in 1 independent"):
        one = discover(irep.images, irep.q[:, :1], progress=False, max_epochs=30)
    assert one.dof == 1 and one.v.shape == (len(irep.q), 1)
    report = one.fidelity
    assert report is not None and (report.image_dof, report.command_dof) == (2, 1)
    assert "the images alone read 2" in report.dof_verdict
    assert "the images alone read 2" in report.summary()
    # Where the images and the commands agree, nothing is said and nothing is bounded.
    assert irep.fidelity is not None and irep.fidelity.image_dof == 2
    assert irep.fidelity.dof_verdict == "DOF 2: one per commanded joint."


def test_what_the_images_read_survives_the_report_record(disk):
    _, irep = disk
    report = joint_fidelity(irep, n_probes=100, image_dof=3)
    record = report.to_record()
    again = FidelityReport.from_record(record, report.distinguishability)
    assert again == report and again.image_dof == 3
    # Files from before the field read None, and say nothing about the images' own count.
    del record["image_dof"]
    old = FidelityReport.from_record(record, report.distinguishability)
    assert old.image_dof is None and old.dof_verdict == "DOF 2: one per commanded joint."
    for bad in (0, 2.5, True, "3"):
        with pytest.raises(TypeError, match="image_dof"):
            FidelityReport.from_record({**record, "image_dof": bad}, report.distinguishability)


@pytest.mark.slow
def test_aliased_pictures_do_not_raise_the_dof_above_the_commands():
    """Point-sampled renders of the 3-link arm read 4 dimensions from the images alone; the
    commands move in 3, and a rigid robot cannot show more, so discover says 3 and why."""
    scene = demo_scene("arm3", obstacles=False, supersample=1)
    s = sample(scene, 2000, seed=0, progress=False)
    assert estimate_dof(s.images).dof == 4  # the images alone read one too many
    with pytest.warns(DofWarning, match="images read 4"):
        irep = discover(s.images, s.q, progress=False, max_epochs=20, picture_model="never")
    assert irep.dof == 3 and irep.v.shape == (2000, 3)
    assert "the images read 4" in irep.dof_evidence and "Aliased" in irep.dof_evidence
    assert irep.fidelity is not None and irep.fidelity.command_dof == 3
    assert irep.fidelity.image_dof == 4
    assert "the images alone read 4" in irep.fidelity.summary()


def test_a_query_says_which_joints_it_cannot_locate(disk):
    """A third commanded joint that moves nothing in view: the query of a held-out picture
    says, per joint, how uncertain it is (the jackknife spread over its neighbours), flags
    the unseen joint as unresolved and is not ``known``; the seen joints stay resolved, as
    the same pictures located by the two-joint i-representation are."""
    scene, irep = disk
    rng = np.random.default_rng(0)
    q3 = np.column_stack([irep.q, rng.uniform(0.0, 1.0, len(irep.q))])
    unseen = discover(irep.images, q3, progress=False, max_epochs=60, dof=2)
    held = sample(scene, 100, seed=3, progress=False)
    batch = unseen.query_many(held.images)
    span = np.ptp(q3, axis=0)
    assert batch.spread.shape == (100, 3) and batch.resolved.shape == (100, 3)
    assert batch.resolved[:, :2].mean() > 0.95 and not batch.resolved[:, 2].any()
    assert not batch.known.any()
    # The unseen joint's spread is a guess's: many percent of its range.
    assert np.median(batch.spread[:, 2] / span[2]) > 0.05
    # The spread of a seen joint is of the size of its error against the truth.
    error = np.abs(batch.q[:, :2] - held.q)
    ratio = np.sqrt(np.mean(error**2, axis=0)) / np.sqrt(np.mean(batch.spread[:, :2] ** 2, axis=0))
    assert np.all((ratio > 0.2) & (ratio < 5)), ratio
    plain = irep.query_many(held.images)
    assert plain.known.mean() > 0.95 and plain.resolved.all(axis=1).mean() > 0.95
    one = unseen.query(held.images[0])
    assert not one.known and list(one.resolved) == [True, True, False]
