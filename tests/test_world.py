"""The simulated robots, cameras and scenes: geometry, rendering and ground truth."""

from __future__ import annotations

import numpy as np
import pytest

from vcs.errors import InputError
from vcs.world import (
    DEMOS,
    Box,
    DiskRobot,
    OrthographicCamera,
    PlanarArm,
    Scara,
    Scene,
    Table,
    TrajectoryArm,
    TwoArmCarrier,
    WallWithHole,
    demo_scene,
    sample,
    two_link_ik,
)
from vcs.world.raster import project_parts, silhouette


@pytest.mark.parametrize("name", DEMOS)
def test_robot_interface(name):
    robot = demo_scene(name).robot
    lim = robot.joint_limits
    assert lim.shape == (robot.n_dof, 2) and np.all(lim[:, 0] < lim[:, 1])
    assert len(robot.joint_names) == robot.n_dof
    q = robot.sample_q(np.random.default_rng(0), 300)
    assert q.shape == (300, robot.n_dof) and q.dtype == np.float64
    assert np.all((q >= lim[:, 0]) & (q <= lim[:, 1]))
    for part in robot.parts(q[0]):
        assert part.footprint.shape[1] == 2 and part.z[0] <= part.z[1]
        assert all(0 <= c <= 255 for c in part.colour)


def test_parts_have_distinct_colours():
    for name in DEMOS:
        scene = demo_scene(name)
        parts = scene.robot.parts(scene.robot.sample_q(np.random.default_rng(0), 1)[0])
        moving = [p.colour for p in parts if "base" not in p.name and p.name != "column"]
        assert len(set(moving)) == len(moving), name
        obstacle_colours = {p.colour for ob in scene.obstacles for p in ob.parts()}
        assert not obstacle_colours & set(moving), name


def test_out_of_limit_q_names_the_joint():
    scene = demo_scene("arm2")
    with pytest.raises(InputError, match="joint2"):
        scene.observe([0.0, 3.0])
    with pytest.raises(InputError, match="shape"):
        scene.observe([0.0, 0.0, 0.0])
    with pytest.raises(InputError, match="finite"):
        scene.collides([np.nan, 0.0])
    with pytest.raises(InputError, match="needs a pose"):
        scene.render(None, "robot")
    with pytest.raises(InputError, match="what"):
        scene.render([0.0, 0.0], "robots")


@pytest.mark.parametrize("name", DEMOS)
def test_distinct_poses_give_distinct_images(name):
    scene = demo_scene(name, obstacles=False)
    rng = np.random.default_rng(1)
    qa, qb = scene.robot.sample_q(rng, 40), scene.robot.sample_q(rng, 40)
    for a, b in zip(qa, qb, strict=True):
        ia, ib = scene.render(a, "robot"), scene.render(b, "robot")
        assert np.abs(ia.astype(int) - ib.astype(int)).max() > 30, (a, b)


@pytest.mark.parametrize("name", DEMOS)
def test_rendering_is_deterministic(name):
    q = demo_scene(name).robot.sample_q(np.random.default_rng(2), 5)
    s1, s2 = demo_scene(name), demo_scene(name)
    for qi in q:
        np.testing.assert_array_equal(s1.render(qi), s2.render(qi))
        np.testing.assert_array_equal(s1.render(qi), s1.render(qi))
    a, b = sample(s1, 20, seed=5, progress=False), sample(s2, 20, seed=5, progress=False)
    np.testing.assert_array_equal(a.images, b.images)
    np.testing.assert_array_equal(a.q, b.q)
    c = sample(s1, 20, seed=6, progress=False)
    assert not np.array_equal(a.q, c.q)


def test_render_what_and_background():
    scene = demo_scene("disk")
    q = np.array([0.2, 0.2])
    bg = scene.background()
    assert bg.shape == (64, 64, 3) and bg.dtype == np.uint8
    assert np.all(bg == scene.floor_colour)
    robot, obstacles, both = (scene.render(q, w) for w in ("robot", "obstacles", "both"))
    changed = lambda img: np.any(img != bg, axis=-1)  # noqa: E731
    assert changed(robot).any() and changed(obstacles).any()
    np.testing.assert_array_equal(changed(both), changed(robot) | changed(obstacles))
    np.testing.assert_array_equal(scene.render(None, "obstacles"), obstacles)


def test_noise_and_lighting():
    scene = demo_scene("arm2", noise_std=6.0, brightness=1.1)
    q = np.array([0.3, -0.4])
    clean = scene.render(q).astype(float)
    noisy = scene.observe(q, rng=np.random.default_rng(0)).astype(float)
    residual = noisy - np.clip(clean * 1.1, 0, 255)
    assert abs(residual.mean()) < 0.5 and 5.0 < residual.std() < 7.0
    again = scene.observe(q, rng=np.random.default_rng(0))
    np.testing.assert_array_equal(noisy, again)
    assert np.array_equal(demo_scene("arm2").observe(q), demo_scene("arm2").render(q))


def test_trajectory_arm_hand_follows_the_line():
    robot = TrajectoryArm()
    s = np.linspace(*robot.joint_limits[0], 50)
    angles = robot.joint_angles(s)
    hands = np.array([robot.arm.joint_positions(a)[-1] for a in angles])
    direction = (robot.end - robot.start) / np.linalg.norm(robot.end - robot.start)
    np.testing.assert_allclose(hands, robot.start + s[:, None] * direction, atol=1e-9)
    with pytest.raises(InputError, match="reach"):
        TrajectoryArm(start=(0.0, 0.0), end=(1.5, 0.0))


def test_two_link_ik_against_forward_kinematics():
    rng = np.random.default_rng(3)
    angles = rng.uniform(-2.5, 2.5, (200, 2))
    arm = PlanarArm(2, (0.6, 0.4))
    hands = np.array([arm.joint_positions(a)[-1] for a in angles])
    for elbow in (1, -1):
        sol, ok = two_link_ik(hands, 0.6, 0.4, elbow)
        assert ok.all()
        back = np.array([arm.joint_positions(a)[-1] for a in sol])
        np.testing.assert_allclose(back, hands, atol=1e-9)
        assert np.all(np.sign(sol[:, 1]) == elbow)


def test_carrier_box_stays_upright_and_held():
    robot = TwoArmCarrier()
    q = robot.sample_q(np.random.default_rng(4), 3000)
    assert q.shape == (3000, 4)
    lim = robot.joint_limits
    assert np.all((q >= lim[:, 0]) & (q <= lim[:, 1]))
    for qi in q:
        x, y, angle = robot.box_pose(qi)
        assert abs(np.degrees(angle)) < 1.0
        left, right = robot.hands(qi)
        assert abs(np.linalg.norm(right - left) - robot.box_size[0]) < 1e-9
    # The closed chain leaves two degrees of freedom: the box positions span an area.
    centres = np.array([robot.box_pose(qi)[:2] for qi in q])
    assert np.ptp(centres[:, 0]) > 0.5 and np.ptp(centres[:, 1]) > 0.5
    assert robot.manifold_dim == 2 and robot.n_dof == 4
    # ... and each box position has one pose: q is a function of the box centre.
    back, ok = robot.q_from_box(centres)
    assert ok.all()
    np.testing.assert_allclose(back, q, atol=1e-9)
    # A pose that breaks the chain shows a tilted box instead of failing.
    assert abs(robot.box_pose(q[0] + [0.2, 0, 0, 0])[2]) > np.radians(1)


def test_known_colliding_and_free_poses():
    disk = demo_scene("disk")  # table centred at (0.5, 0.55), 0.5 x 0.12
    assert disk.collides([0.5, 0.55]) and disk.collides([0.25, 0.45])
    assert not disk.collides([0.5, 0.3]) and not disk.collides([0.1, 0.9])
    arm = demo_scene("arm2")  # box near (0.55, 0.45)
    assert arm.collides([np.arctan2(0.45, 0.55), 0.0])
    assert not arm.collides([-np.pi / 2, 0.0])
    carrier = demo_scene("carrier")  # wall at y = 0.9, hole |x| < 0.6
    q_low, ok_low = carrier.robot.q_from_box([(0.0, 0.45)])
    q_wall, ok_wall = carrier.robot.q_from_box([(0.6, 0.9)])  # box half outside the hole
    q_hole, ok_hole = carrier.robot.q_from_box([(0.0, 1.05)])  # box and forearms in it
    assert ok_low[0] and ok_wall[0] and ok_hole[0]
    assert not carrier.collides(q_low[0]) and carrier.collides(q_wall[0])
    assert not carrier.collides(q_hole[0])


def test_scara_collisions_respect_heights():
    scene = demo_scene("scara")  # low box (h = 0.15) at (0.6, -0.3); pillar (h = 1.0)
    robot = scene.robot
    # Put the quill axis over the low box's centre by inverse kinematics.
    sol, ok = two_link_ik([(0.6, -0.3)], *robot.link_lengths, elbow=1)
    assert ok[0]
    t1, t2 = sol[0]
    assert not scene.collides([t1, t2, 0.0, 0.0])
    assert scene.collides([t1, t2, robot.travel, 0.0])

    def bottom(lower):
        return robot.tool_top(lower) - robot.tool_thickness

    touch = bottom(0.0) - 0.15  # the quill position at which the tool meets the box's top
    assert not scene.collides([t1, t2, touch - 1e-3, 0.0])
    assert scene.collides([t1, t2, touch + 1e-3, 0.0])
    # The pillar is taller than the arm: the links hit it whatever the quill does.
    sol, _ = two_link_ik([(-0.5, 0.55)], *robot.link_lengths, elbow=1)
    assert scene.collides([*sol[0], 0.0, 0.0])


def test_scara_lowering_shrinks_the_tool_and_wrist_turns_it():
    robot = Scara()

    def tool_area(q):
        tool = [p for p in robot.parts(q) if p.name.startswith("tool")]
        return silhouette(project_parts(tool, cam), (256, 256), False).sum()

    cam = robot.ceiling_camera(resolution=(256, 256))
    up, down = tool_area([0.3, 0.8, 0.0, 0.0]), tool_area([0.3, 0.8, robot.travel, 0.0])
    assert down < 0.7 * up  # farther from the camera, smaller (area ratio ~0.62)
    scene = Scene(robot)
    a, b = scene.render([0.3, 0.8, 0.1, -1.0]), scene.render([0.3, 0.8, 0.1, 1.0])
    assert np.abs(a.astype(int) - b.astype(int)).max() > 50


def test_several_cameras():
    robot = Scara()
    scene = Scene(robot, cameras=[robot.ceiling_camera(), robot.side_camera()])
    assert scene.camera_names == ("ceiling", "side")
    q = np.array([0.3, 0.8, 0.0, 0.5])
    img = scene.observe(q)
    assert img.shape == (2, 64, 64, 3)
    assert scene.robot_mask(q).shape == (2, 64, 64)
    # Lowering the quill shows in the side view.
    lowered = scene.observe(q + [0, 0, robot.travel, 0])
    assert np.abs(lowered[1].astype(int) - img[1].astype(int)).max() > 50
    s = sample(scene, 6, progress=False)
    assert s.images.shape == (6, 2, 64, 64, 3) and s.camera_names == ("ceiling", "side")
    np.testing.assert_array_equal(s.images[0], scene.observe(s.q[0], "robot"))
    with pytest.raises(InputError, match="resolution"):
        Scene(robot, cameras=[robot.ceiling_camera(), robot.side_camera(resolution=(32, 32))])


def test_silhouettes_against_brute_force():
    """Conservative masks hold every pixel a polygon touches; centre masks match a point test."""
    from matplotlib.path import Path

    rng = np.random.default_rng(5)
    cam = OrthographicCamera((0.0, 0.0), 2.0, (24, 24))
    fine = 16  # samples per pixel side, plus the pixel edges themselves
    offs = np.linspace(-0.5, 0.5, fine + 1)
    for _ in range(40):
        robot = PlanarArm(2, rng.uniform(0.2, 0.5, 2), link_width=rng.uniform(0.02, 0.2))
        proj = project_parts(robot.parts(rng.uniform(-2, 2, 2)), cam)
        cons = silhouette(proj, cam.resolution, True)
        centre = silhouette(proj, cam.resolution, False)
        jj, ii = np.meshgrid(np.arange(24), np.arange(24))
        hit = np.zeros((24, 24), bool)
        inside_centre = np.zeros((24, 24), bool)
        for pr in proj:
            path = Path(pr.outline)
            for du in offs:
                for dv in offs:
                    pts = np.column_stack([(jj + du).ravel(), (ii + dv).ravel()])
                    hit |= path.contains_points(pts, radius=1e-9).reshape(24, 24)
            pts = np.column_stack([jj.ravel(), ii.ravel()])
            inside_centre |= path.contains_points(pts).reshape(24, 24)
        assert not (hit & ~cons).any()
        assert cons.sum() <= hit.sum() + 4 * 24  # grown by at most the touched border pixels
        assert (centre ^ inside_centre).sum() <= 2  # points exactly on an edge may differ
        assert not (centre & ~cons).any()


def _vct_scenes():
    return {
        "disk": Scene(
            DiskRobot(),
            [Table(center=(0.5, 0.55), size=(0.6, 0.12)), Box((0.2, 0.2), (0.1, 0.15), 0.5)],
        ),
        "arm2": Scene(
            PlanarArm(2),
            [Box((0.55, 0.45), (0.25, 0.2), 0.3), Box((-0.5, -0.6), (0.05, 0.3), 1.0)],
        ),
        "arm3": Scene(
            PlanarArm(3),
            [Box((0.0, 0.6), (0.5, 0.04), 0.0), Box((-0.7, 0.1), (0.08, 0.08), 0.7)],
        ),
        "carrier": Scene(
            TwoArmCarrier(),
            [
                WallWithHole(start=(-1.6, 0.9), end=(1.6, 0.9), hole=(1.15, 2.05)),
                Box((0.0, 0.25), (0.2, 0.05)),
            ],
        ),
    }


@pytest.mark.parametrize("name", ["disk", "arm2", "arm3", "carrier"])
def test_visual_collision_theorem_top_down(name):
    """Theorem 2 on an orthographic top-down camera: a colliding pose always shows robot and
    obstacle silhouettes that overlap; the converse is merely conservative (reported)."""
    scene = _vct_scenes()[name]
    obstacle = scene.obstacle_mask()
    q = scene.robot.sample_q(np.random.default_rng(7), 2500)
    collide = np.array([scene.collides(qi) for qi in q])
    overlap = np.array([(scene.robot_mask(qi) & obstacle).any() for qi in q])
    assert 0.05 < collide.mean() < 0.95, "the test must see both outcomes"
    assert not (collide & ~overlap).any(), q[collide & ~overlap][:3]
    # The converse (overlap implies collision) fails only near contact: report how often.
    print(
        f"{name}: {collide.mean():.1%} collide, {(overlap & ~collide).mean():.1%} free poses "
        "flagged by the silhouettes"
    )


def test_visual_collision_theorem_scara_perspective():
    scene = demo_scene("scara")
    obstacle = scene.obstacle_mask()
    q = scene.robot.sample_q(np.random.default_rng(8), 1500)
    collide = np.array([scene.collides(qi) for qi in q])
    overlap = np.array([(scene.robot_mask(qi) & obstacle).any() for qi in q])
    assert collide.any() and not collide.all()
    assert not (collide & ~overlap).any()
    # With perspective the silhouettes are much more conservative (paper, section IV).
    assert (overlap & ~collide).sum() > 0


def test_sample_arguments():
    scene = demo_scene("disk")
    s = sample(scene, 3, seed=0, what="both", progress=True)
    assert np.array_equal(s.images[0], scene.render(s.q[0], "both"))
    assert len(sample(scene, 0, progress=False)) == 0
    with pytest.raises(InputError):
        sample(scene, 3, what="obstacles")
    with pytest.raises(InputError):
        Scene(DiskRobot(), noise_std=-1)
    with pytest.raises(InputError):
        WallWithHole(start=(0, 0), end=(1, 0), hole=(0.5, 2.0))


def test_free_poses_are_collision_free_commands_within_the_limits():
    scene = demo_scene("arm2")
    poses = scene.free_poses(np.random.default_rng(0), 25)
    assert len(poses) == 25
    lo, hi = scene.robot.joint_limits[:, 0], scene.robot.joint_limits[:, 1]
    for q in poses:
        assert np.all((lo <= q) & (q <= hi)) and not scene.collides(q)
    again = scene.free_poses(np.random.default_rng(0), 25)
    np.testing.assert_array_equal(np.array(poses), np.array(again))
    # The obstacle takes part of the space: some draws must have been refused.
    draws = scene.robot.sample_q(np.random.default_rng(0), 200)
    assert any(scene.collides(q) for q in draws)
