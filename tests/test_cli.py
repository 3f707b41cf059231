"""The ``vcs`` command: real runs in a subprocess-free way (``main(argv)``), real files."""

from __future__ import annotations

import json
import re
import subprocess
import sys
import warnings
from pathlib import Path

import cv2
import numpy as np
import pytest
from report_pages import read_page

from vcs.app.cli import EXIT_BAD_INPUT, EXIT_NO_PATH, _show_vcs_warning, main
from vcs.app.report.words import REFUSAL_SENTENCES
from vcs.app.truth import VERDICTS
from vcs.errors import DofWarning, ObstaclePictureWarning, PlanReason
from vcs.world import demo_scene, obstacle_pictures, sample

#: The sections of algorithm 1 on every plan page, and those of one plan.
IREP_SECTIONS = ["sightings", "dof", "vcs", "distinguishability"]
PLAN_SECTIONS = [*IREP_SECTIONS, "obstacle", "ends", "roadmap"]


def _write_png(path, rgb):
    assert cv2.imwrite(str(path), cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR))
    return str(path)


@pytest.mark.parametrize("command", [[], ["demo"], ["discover"], ["plan"], ["dof"]])
def test_every_command_has_help(command, capsys):
    with pytest.raises(SystemExit) as e:
        main([*command, "--help"])
    assert e.value.code == 0
    assert "usage: vcs" in capsys.readouterr().out


def test_python_dash_m_runs_the_same_command():
    out = subprocess.run(
        [sys.executable, "-m", "vcs", "--help"], capture_output=True, text=True, check=True
    )
    assert "demo" in out.stdout and "discover" in out.stdout and "plan" in out.stdout


@pytest.fixture(scope="module")
def robot_data(tmp_path_factory):
    """A user's robot as files: a folder of sightings and their commands."""
    folder = tmp_path_factory.mktemp("robot")
    images = folder / "images"
    images.mkdir()
    s = sample(demo_scene("disk", obstacles=False), 700, seed=0, progress=False)
    for i, img in enumerate(s.images):
        _write_png(images / f"{i:05d}.png", img)
    q_csv = folder / "q.csv"
    q_csv.write_text("x,y\n" + "\n".join(f"{a:.8f},{b:.8f}" for a, b in s.q) + "\n")
    return folder, images, q_csv


@pytest.fixture(scope="module")
def irep_file(robot_data):
    folder, images, q_csv = robot_data
    out = folder / "disk.vcs"
    code = main(["discover", "--images", str(images), "--q", str(q_csv), "--out", str(out)])
    assert code == 0
    return out


def test_discover_writes_the_i_representation_and_its_scree_plot(irep_file, capsys):
    import vcs

    irep = vcs.IRepresentation.load(irep_file)
    assert irep.dof == 2 and irep.joint_names == ("x", "y") and irep.n_sightings == 700
    assert irep.settings.geodesics == "triangles" and irep.settings.disconnected == "raise"
    assert irep.settings.smoothing == 30.0 and irep.settings.tangents == "commands"
    scree = irep_file.with_name("disk-scree.png")
    assert cv2.imread(str(scree)) is not None


def test_discover_passes_the_vcs_settings_on(robot_data):
    import vcs

    folder, images, q_csv = robot_data
    out = folder / "raw.vcs"
    args = ["discover", "--images", str(images), "--q", str(q_csv), "--out", str(out)]
    assert main([*args, "--dof", "2", "--smoothing", "0", "--geodesics", "edges", "--quiet"]) == 0
    settings = vcs.IRepresentation.load(out).settings
    assert settings.smoothing == 0.0 and settings.geodesics == "edges"
    assert settings.dof == 2
    assert not out.with_name("raw-scree.png").exists()  # a given DOF has no curve


def test_discover_takes_the_joints_periods_and_picture_epochs_and_says_so(robot_data, capsys):
    import vcs

    folder, images, q_csv = robot_data
    out = folder / "turning.vcs"
    args = ["discover", "--images", str(images), "--q", str(q_csv), "--out", str(out)]
    capsys.readouterr()
    assert (
        main([*args, "--dof", "2", "--quiet", "--periods", "y=1.5", "--picture-epochs", "7"]) == 0
    )
    assert "Turning full circles: y (period 1.5)" in capsys.readouterr().out
    irep = vcs.IRepresentation.load(out)
    np.testing.assert_array_equal(irep.periods.periods, [0.0, 1.5])
    assert irep.settings.picture_epochs == 7
    assert main([*args, "--dof", "2", "--quiet", "--periods", "y"]) == 2
    assert "--periods takes auto, none or NAME=PERIOD" in capsys.readouterr().err


def test_plan_prints_collision_free_via_points(irep_file, tmp_path, capsys):
    scene = demo_scene("disk")
    obstacle = _write_png(tmp_path / "table.png", scene.observe(None, "obstacles"))
    start, goal = np.array([0.2, 0.2]), np.array([0.75, 0.85])
    capsys.readouterr()
    code = main(
        [
            "plan",
            str(irep_file),
            "--obstacle",
            obstacle,
            "--start",
            _write_png(tmp_path / "start.png", scene.observe(start, "both")),
            "--goal-q",
            *map(str, goal),
            "--report",
            str(tmp_path / "report"),
        ]
    )
    assert code == 0
    lines = capsys.readouterr().out.strip().splitlines()
    assert lines[0] == "x,y"
    route = np.array([[float(v) for v in line.split(",")] for line in lines[1:]])
    np.testing.assert_allclose(route[-1], goal, atol=1e-6)
    assert np.linalg.norm(route[0] - start) < 0.03  # located from the picture
    assert not any(scene.collides(q) for q in route)  # the table lies between them
    assert cv2.imread(str(tmp_path / "report" / "vcs.png")) is not None
    # The filmstrip shows the robot in the workspace with the table, not the empty room.
    with_table, empty = scene.observe(None, "obstacles"), scene.observe(None, "empty")
    table = with_table[np.any(with_table != empty, axis=-1)]
    colours, counts = np.unique(table, axis=0, return_counts=True)
    table_rgb = colours[np.argmax(counts)]
    strip = cv2.cvtColor(cv2.imread(str(tmp_path / "report" / "filmstrip.png")), cv2.COLOR_BGR2RGB)
    assert np.all(strip == table_rgb, axis=-1).sum() > 100
    # The start and the goal as they were given: the picture beside its nearest sighting, the
    # commands with their nearest sighting alone, each captioned.
    page = read_page(tmp_path / "report" / "index.html")
    ends = page.sections["ends"]
    assert ends.images == ["start.png", "goal.png"] and len(ends.captions) == 2
    assert "start picture as given" in ends.captions[0]
    assert "given as commands q = (0.75 0.85)" in ends.captions[1]
    said = re.search(r"start\.png; the visual query puts it at q = \((\S+) (\S+)\)", ends.text)
    assert said is not None and np.linalg.norm(np.array(said.groups(), float) - start) < 0.03
    assert "Goal: given as commands, q = (0.75 0.85), not as a picture" in ends.text
    widths = [cv2.imread(str(tmp_path / "report" / f)).shape[1] for f in ends.images]
    assert widths[0] > 1.8 * widths[1]  # two pictures for the start, one for the goal


def test_plan_takes_a_joint_of_a_pictured_goal_as_a_command(irep_file, tmp_path, capsys):
    """``--goal IMG --goal-q-joint y=0.83``: the picture places x, the command gives y; the
    route ends there, and says the clearance it keeps."""
    scene = demo_scene("disk")
    obstacle = _write_png(tmp_path / "table.png", scene.observe(None, "obstacles"))
    goal = np.array([0.75, 0.85])
    picture = _write_png(tmp_path / "goal.png", scene.observe(goal, "both"))
    base = ["plan", str(irep_file), "--obstacle", obstacle, "--start-q", "0.2", "0.2"]
    capsys.readouterr()
    assert main([*base, "--goal", picture, "--goal-q-joint", "y=0.83"]) == 0
    printed = capsys.readouterr()
    route = np.array([[float(v) for v in r.split(",")] for r in printed.out.split()[1:]])
    assert route[-1, 1] == 0.83 and abs(route[-1, 0] - goal[0]) < 0.02
    assert not any(scene.collides(q) for q in route)
    assert re.search(r"the robot keeps at least \d+ px from obstacle 0", printed.err)
    for bad, said in [
        (["--goal", picture, "--goal-q-joint", "wrist=0.1"], "not joints of this"),
        (["--goal", picture, "--goal-q-joint", "y"], "takes NAME=VALUE"),
        (["--goal", picture, "--goal-q-joint", "y=nan"], "takes NAME=VALUE"),
        (["--goal-q", "0.7", "0.8", "--goal-q-joint", "y=0.8"], "goes with --goal IMAGE"),
    ]:
        assert main([*base, *bad]) == EXIT_BAD_INPUT
        assert said in capsys.readouterr().err


def test_plan_report_is_a_page_of_the_scene_with_the_obstacle(irep_file, tmp_path):
    """vcs plan --report: one section per stage, every picture loads, and the pictures of the
    plan show the workspace with the table, as the obstacle picture does."""
    scene = demo_scene("disk")
    obstacle = _write_png(tmp_path / "table.png", scene.observe(None, "obstacles"))
    folder = tmp_path / "report"
    ends = ["--start-q", "0.2", "0.2", "--goal-q", "0.75", "0.85"]
    argv = ["plan", str(irep_file), "--obstacle", obstacle, *ends, "--csv", str(tmp_path / "r.csv")]
    assert main([*argv, "--report", str(folder)]) == 0
    page = read_page(folder / "index.html")
    assert page.order == [*PLAN_SECTIONS, "execution"]
    assert "summary.json" in page.links
    numbers = json.loads((folder / "summary.json").read_text())
    route = np.loadtxt(tmp_path / "r.csv", delimiter=",", skiprows=1)
    assert numbers["plan"]["via_points"] == len(route) and numbers["dof"] == 2
    assert "one picture without the robot" in page.sections["obstacle"].text
    # The segmented obstacle's size, against the pixels where the table changes the picture.
    with_table, empty = scene.observe(None, "obstacles"), scene.observe(None, "empty")
    table = np.any(with_table != empty, axis=-1)
    said = re.search(r"covers (\d+) pixels", page.sections["obstacle"].text)
    assert said is not None and abs(int(said[1]) - table.sum()) <= 0.05 * table.sum()
    assert "No robot was moved" in page.sections["execution"].text


def test_a_refused_plan_still_writes_a_page_that_says_why(irep_file, tmp_path, capsys):
    """A start on the table: no route, exit EXIT_NO_PATH as without --report, and a page with
    the scene, the ends and the roadmap that says why in words; no execution section."""
    scene = demo_scene("disk")
    obstacle = _write_png(tmp_path / "table.png", scene.observe(None, "obstacles"))
    goal = _write_png(tmp_path / "goal.png", scene.observe(np.array([0.8, 0.8]), "both"))
    folder = tmp_path / "report"
    argv = ["plan", str(irep_file), "--obstacle", obstacle, "--goal", goal, "--start-q"]
    assert scene.collides(np.array([0.5, 0.55]))  # the ground truth agrees: it is blocked
    assert main([*argv, "0.5", "0.55", "--report", str(folder)]) == EXIT_NO_PATH
    captured = capsys.readouterr()
    assert captured.out == ""  # no via-points to execute
    assert "(start_blocked)" in captured.err and "report:" in captured.err
    page = read_page(folder / "index.html")
    assert page.order == PLAN_SECTIONS  # nothing to execute
    why = f"No route was planned: {REFUSAL_SENTENCES[PlanReason.START_BLOCKED]}."
    assert why in page.sections["roadmap"].text and why in page.lead
    # The planner's own words say more: what the pictures showed, and what stood in for the
    # pose offline.
    said = page.sections["roadmap"].text
    assert "The planner said" in said and "px shared with obstacle 0" in said
    assert "judged by its nearest sighting" in said
    # The VCS, and the overlap the refusal rests on: the silhouette it was judged by, in the
    # planner's colours, sharing pixels with the table as the message counts them.
    assert page.sections["roadmap"].images == ["vcs.png", "start-overlap.png"]
    assert "the start (green) and the goal (star)" in page.sections["roadmap"].captions[0]
    overlap = cv2.cvtColor(cv2.imread(str(folder / "start-overlap.png")), cv2.COLOR_BGR2RGB)
    assert np.all(overlap == (255, 220, 0), axis=-1).sum() > 0  # the shared pixels, yellow
    assert page.sections["obstacle"].images == ["obstacle.png"]
    assert page.sections["ends"].images == ["start.png", "goal.png"]
    numbers = json.loads((folder / "summary.json").read_text())
    assert numbers["plan"]["found"] is False and numbers["plan"]["reason"] == "start_blocked"
    np.testing.assert_allclose(numbers["plan"]["start_q"], [0.5, 0.55])
    assert np.linalg.norm(np.array(numbers["plan"]["goal_q"]) - 0.8) < 0.03  # located
    # Far outside the sighted room: the planner's own numbers are kept, the goal not marked.
    far = tmp_path / "far"
    argv = ["plan", str(irep_file), "--obstacle", obstacle, "--start-q", "0.2", "0.2"]
    assert main([*argv, "--goal-q", "5", "5", "--report", str(far)]) == EXIT_NO_PATH
    roadmap = read_page(far / "index.html").sections["roadmap"]
    assert REFUSAL_SENTENCES[PlanReason.OUTSIDE_SIGHTED_SPACE] in roadmap.text
    assert "The planner said: goal: the pose is outside the sighted space" in roadmap.text
    assert "goal not marked: outside the sighted range" in roadmap.captions[0]
    assert "outside the range the robot was sighted in" in read_page(far / "index.html").text
    # A start picture without the robot in it: not located, and the page says so.
    empty = _write_png(tmp_path / "empty.png", scene.observe(None, "obstacles"))
    hidden = tmp_path / "hidden"
    argv = ["plan", str(irep_file), "--obstacle", obstacle, "--start", empty, "--goal", goal]
    assert main([*argv, "--report", str(hidden)]) == EXIT_NO_PATH
    page = read_page(hidden / "index.html")
    assert "empty.png, in which the robot is not visible" in page.sections["ends"].text
    assert page.sections["ends"].images == ["start.png", "goal.png"]
    assert REFUSAL_SENTENCES[PlanReason.NOT_VISIBLE] in page.sections["roadmap"].text


def test_plan_with_obstacle_pictures_that_show_the_robot(irep_file, tmp_path, capsys):
    scene = demo_scene("disk")
    pictures = obstacle_pictures(scene, n=4)[0]
    paths = [_write_png(tmp_path / f"o{i}.png", p) for i, p in enumerate(pictures)]
    code = main(
        [
            "plan",
            str(irep_file),
            "--obstacle",
            ",".join(paths),
            "--start-q",
            "0.2",
            "0.2",
            "--goal-q",
            "0.8",
            "0.8",
            "--csv",
            str(tmp_path / "route.csv"),
        ]
    )
    assert code == 0
    route = np.loadtxt(tmp_path / "route.csv", delimiter=",", skiprows=1)
    assert not any(scene.collides(q) for q in route)


def test_plan_many_pairs_in_one_run(irep_file, tmp_path, capsys):
    """--pairs plans each row on one roadmap; the summary gives each row's outcome and reason,
    judged here by the simulator's ground truth."""
    scene = demo_scene("disk")
    obstacle = _write_png(tmp_path / "table.png", scene.observe(None, "obstacles"))
    _write_png(tmp_path / "start.png", scene.observe(np.array([0.2, 0.8]), "both"))
    rows = [
        "start,start_x,start_y,goal_x,goal_y",
        ",0.2,0.2,0.8,0.8",  # free: planned
        ",0.2,0.2,0.5,0.55",  # the goal on the table
        ",0.2,0.2,5,5",  # far outside the room
        "start.png,,,0.8,0.2",  # a picture of the start
        ",0.2,zero,0.8,0.8",  # not a number: that row alone fails
        "missing.png,,,0.8,0.2",  # no such picture
    ]
    (tmp_path / "pairs.csv").write_text("\n".join(rows) + "\n")
    out = tmp_path / "plans"
    base = ["plan", str(irep_file), "--obstacle", obstacle, "--pairs", str(tmp_path / "pairs.csv")]
    code = main([*base, "--out", str(out), "--margin", "1", "--report", str(out)])
    assert code == EXIT_NO_PATH  # not every pair planned
    lines = (out / "summary.csv").read_text().splitlines()
    assert lines[0] == "row,found,reason,length,via_points"
    outcome = {int(r.split(",")[0]): r.split(",")[1:3] for r in lines[1:]}
    assert outcome == {
        1: ["yes", ""],
        2: ["no", "goal_blocked"],
        3: ["no", "outside_sighted_space"],
        4: ["yes", ""],
        5: ["no", "bad_input"],
        6: ["no", "bad_input"],
    }
    for row in (1, 4):
        route = np.loadtxt(out / f"pair-{row:04d}.csv", delimiter=",", skiprows=1)
        assert not any(scene.collides(q) for q in route)
    assert "planned 2 of 6 pairs" in capsys.readouterr().err
    # The page of them all: the scene, every route in the roadmap, each pair's outcome, and
    # the refusals counted by reason in words, as summary.csv has them.
    page = read_page(out / "index.html")
    assert page.order == [*IREP_SECTIONS, "obstacle", "roadmap", "pairs"]
    assert page.sections["obstacle"].images == ["obstacle.png"]
    assert "the 2 routes planned in red" in page.sections["roadmap"].captions[0]
    pairs = page.sections["pairs"]
    (table,) = pairs.tables
    assert [int(r[0]) for r in table[1:]] == list(range(1, 7))
    for r in table[1:]:
        assert r[3].startswith("planned" if outcome[int(r[0])][0] == "yes" else ("refused", "not"))
    assert table[4][1] == "start.png" and table[5][1].replace("\N{NO-BREAK SPACE}", " ") == (
        "q = (0.2 zero)"
    )
    goal_blocked = REFUSAL_SENTENCES[PlanReason.GOAL_BLOCKED]
    assert f"1 plan refused: {goal_blocked}." in pairs.text
    assert "2 pairs not planned: the row could not be read." in pairs.text
    # Each refusal in full: what the pictures showed, not the reason's sentence alone.
    assert table[2][3].startswith("refused (goal): goal: the pose's pictures overlap")
    assert "px shared with obstacle 0" in table[2][3]
    assert "judged by its nearest sighting" in table[2][3]
    # The ends of every pair read, as thumbnails with their located or given commands; the
    # routes in joint space beside the deleted sightings.
    # Row 2's goal is on the table: the overlap it was refused by is drawn.
    assert pairs.images == ["pairs.png", "pair-0002-overlap.png", "pair-ends.png"]
    assert "summary.csv" in page.links
    assert page.sections["roadmap"].images == ["vcs.png", "joints.png"]
    assert "clearance in the pictures" in page.sections["roadmap"].captions[1]
    numbers = json.loads((out / "summary.json").read_text())["pairs"]
    assert numbers["found"] == 2 and numbers["pairs"] == 6
    assert numbers["failures"] == {"goal_blocked": 1, "outside_sighted_space": 1, "bad_input": 2}
    route = np.loadtxt(out / "pair-0001.csv", delimiter=",", skiprows=1)
    assert numbers["rows"][0]["via_points"] == len(route)
    assert main(base) == EXIT_BAD_INPUT  # --out is needed
    assert "--pairs needs --out" in capsys.readouterr().err


def test_failures_exit_non_zero_with_a_message(irep_file, tmp_path, capsys):
    scene = demo_scene("disk")
    obstacle = _write_png(tmp_path / "table.png", scene.observe(None, "obstacles"))
    base = ["plan", str(irep_file), "--obstacle", obstacle]
    on_table = ["--start-q", "0.5", "0.55", "--goal-q", "0.2", "0.2"]
    assert main(base + on_table) == EXIT_NO_PATH
    err = capsys.readouterr().err
    assert "(start_blocked)" in err and "start: the pose's pictures overlap an obstacle" in err
    # Offline, it says what stood in for the pose: its nearest sighting, how far it is.
    assert "judged by its nearest sighting" in err and "px shared with obstacle 0" in err
    # A goal far outside the sighted room is refused, not planned to.
    far = ["--start-q", "0.2", "0.2", "--goal-q", "5", "5"]
    assert main(base + far) == EXIT_NO_PATH
    assert "(outside_sighted_space) goal" in capsys.readouterr().err.replace(":", "")
    assert main(["plan", str(tmp_path / "missing.vcs"), "--obstacle", obstacle]) == (EXIT_BAD_INPUT)
    assert "missing.vcs" in capsys.readouterr().err
    small = _write_png(tmp_path / "small.png", np.zeros((32, 32, 3), np.uint8))
    ends = ["--start-q", "0.2", "0.2", "--goal-q", "0.8", "0.8"]
    code = main(["plan", str(irep_file), "--obstacle", small, *ends])
    assert code == EXIT_BAD_INPUT
    assert "obstacle picture" in capsys.readouterr().err
    code = main(["plan", str(irep_file), "--obstacle", obstacle, "--start-q", "0.2", "0.2"])
    assert code == EXIT_BAD_INPUT
    assert "goal" in capsys.readouterr().err
    code = main(["discover", "--images", str(tmp_path / "nope"), "--q", "q.csv", "--out", "x"])
    assert code == EXIT_BAD_INPUT
    assert "does not exist" in capsys.readouterr().err


def test_demo_runs_the_paper_end_to_end(tmp_path, capsys):
    out = tmp_path / "report"
    assert main(["demo", "disk", "--n", "700", "--out", str(out), "--quiet"]) == 0
    summary = json.loads((out / "summary.json").read_text())
    assert summary["estimated_dof"] == 2
    assert summary["roadmap"]["colliding_kept"] == 0
    assert summary["plan"]["execution_collision_free"] is True
    assert summary["trials"]["collision_free_share"] == 1.0
    # Every refused pair is judged by the truth; nodes added while planning are truly free.
    judged = summary["trials"]["failures_by_truth"]
    assert set(judged) <= set(VERDICTS)
    assert sum(sum(c.values()) for c in judged.values()) == sum(
        summary["trials"]["failures"].values()
    )
    assert summary["roadmap"]["added_colliding"] == 0
    assert summary["figure6"]["ratio"] > 3
    # Each joint's error of either learner, whose mean square is the learner's overall one.
    for learner in ("image", "vcs"):
        per_joint = np.asarray(summary["figure6"][f"{learner}_rmse_per_joint"])
        assert per_joint.shape == (2,)
        overall = summary["figure6"][f"{learner}_rmse"]
        assert np.sqrt(np.mean(per_joint**2)) == pytest.approx(overall, rel=1e-6)
    html = (out / "index.html").read_text()
    for name in ("scree.png", "figure6.png", "vcs.png", "filmstrip.png", "execution.gif"):
        assert (out / name).is_file() and name in html
    route = np.loadtxt(out / "path.csv", delimiter=",", skiprows=1)
    assert route.shape[1] == 2


def test_demo_all_skips_a_robot_whose_extra_is_missing(tmp_path, monkeypatch, capsys):
    # `vcs demo all` on a machine without pybullet: the URDF arms are skipped, saying which
    # extra brings them, and the other case studies still make the table.
    import vcs.app.demo as demo
    from vcs.errors import MissingDependencyError

    def run(name, folder, **_):
        if name == "panda":
            raise MissingDependencyError("URDF robots need pybullet: 'visual-cspace[urdf]'")
        return {
            "robot": name,
            "true_dof": 2,
            "estimated_dof": 2,
            "residual_variance": [0.5, 0.01],
            "trials": {"found": 3, "pairs": 4, "collision_free_share": 1.0},
            "figure6": {"ratio": 2.0},
            "seconds_total": 1.0,
        }

    monkeypatch.setattr(demo, "DEMO_SETTINGS", {"disk": None, "panda": None})
    monkeypatch.setattr(demo, "run_demo", run)
    # One job: the cases run in this process, where the stand-in for run_demo is.
    assert main(["demo", "all", "--out", str(tmp_path), "--quiet", "--jobs", "1"]) == 0
    captured = capsys.readouterr()
    assert "panda: skipped" in captured.err and "visual-cspace[urdf]" in captured.err
    rows = captured.out.splitlines()
    assert any(r.split()[0] == "disk" for r in rows if r.strip())
    assert not any(r.split()[0] == "panda" for r in rows if r.strip())


def test_a_scree_plot_without_a_curve_still_marks_the_dof(tmp_path):
    from vcs.app.plots import scree_plot

    png = scree_plot(np.full(6, np.nan), 3, tmp_path / "given.png")
    assert cv2.imread(str(png)) is not None


def test_bad_input_is_one_line_exit_2_and_no_traceback(irep_file, robot_data, tmp_path, capfd):
    """Bad pictures, paths and files: one ``vcs: error:`` line naming the culprit, exit 2, no
    traceback and no line of OpenCV's or libpng's own."""
    _, images, q_csv = robot_data
    irep = str(irep_file)
    table = _write_png(tmp_path / "table.png", demo_scene("disk").observe(None, "obstacles"))
    small = _write_png(tmp_path / "small.png", np.zeros((32, 32, 3), np.uint8))
    damaged = tmp_path / "damaged.png"
    png = bytearray(Path(table).read_bytes())
    png[100] ^= 0xFF
    damaged.write_bytes(bytes(png))
    latin1 = tmp_path / "latin1.csv"
    latin1.write_bytes("x,y\n\xe9,1\n".encode("latin1"))
    gone = str(tmp_path / "gone.png")
    ends = ["--start-q", "0.2", "0.2", "--goal-q", "0.8", "0.8"]
    cases = [
        (["plan", irep, "--obstacle", f"{table},{small}", *ends], "of one size: .*64x64.*32x32"),
        (["plan", irep, "--obstacle", gone, *ends], "gone.png: no such file"),
        (["plan", irep, "--obstacle", str(damaged), *ends], "damaged.png: cannot be decoded"),
        (["plan", irep, "--obstacle", table, "--start", gone, *ends[3:]], "gone.png"),
        (
            ["plan", irep, "--obstacle", table, *ends, "--csv", str(tmp_path / "no" / "p.csv")],
            r"--csv .*p.csv: the folder .*no does not exist",
        ),
        (["plan", str(tmp_path), "--obstacle", table, *ends], "is a folder"),
        (
            ["discover", "--images", str(images), "--q", str(latin1), "--out", "x.vcs"],
            "latin1.csv: not UTF-8",
        ),
    ]
    capfd.readouterr()
    for argv, match in cases:
        code = main(argv)
        err = capfd.readouterr().err
        assert code == EXIT_BAD_INPUT, (argv, err)
        assert re.search(match, err) and err.startswith("vcs: error: "), (argv, err)
        assert err.count("\n") == 1 and "Traceback" not in err and "WARN" not in err, err


def test_discover_checks_its_output_before_the_work(robot_data, tmp_path, capsys, monkeypatch):
    _, images, q_csv = robot_data

    def no_work(*args, **kwargs):
        raise AssertionError("the sightings were read before --out was checked")

    monkeypatch.setattr("vcs.io.sightings.Sightings.from_folder", no_work)
    out = tmp_path / "missing_dir" / "a.vcs"
    assert main(["discover", "--images", str(images), "--q", str(q_csv), "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert f"--out {out}: the folder {out.parent} does not exist" in err and ".tmp" not in err
    assert main(["discover", "--images", str(images), "--q", str(q_csv), "--out", str(tmp_path)])
    assert "is a folder; give a file name" in capsys.readouterr().err


@pytest.mark.parametrize("category", [DofWarning, ObstaclePictureWarning])
def test_vcs_warnings_print_as_one_line_a_person_reads(category, capsys):
    """vcs's own warnings reach the terminal as ``vcs: warning: ...``, not as Python's
    file-and-line form."""
    with warnings.catch_warnings():
        warnings.simplefilter("always")
        warnings.showwarning = _show_vcs_warning
        warnings.warn("the images read DOF 4", category, stacklevel=1)
    err = capsys.readouterr().err
    assert err == "vcs: warning: the images read DOF 4\n"


def test_planning_from_a_saved_file_needs_no_torch(irep_file, tmp_path):
    """A saved i-representation loads, maps and plans offline from commands in numpy: torch,
    which takes more than a second to import, is not imported (what `vcs plan` starts in)."""
    import subprocess
    import sys

    scene = demo_scene("disk")
    obstacle = _write_png(tmp_path / "table.png", scene.observe(None, "obstacles"))
    code = (
        "import sys\n"
        "from vcs.app.cli import main\n"
        f"argv = ['plan', {str(irep_file)!r}, '--obstacle', {obstacle!r}, '--start-q', '0.2', "
        "'0.2', '--goal-q', '0.8', '0.85', '--csv', " + repr(str(tmp_path / "out.csv")) + "]\n"
        "assert main(argv) == 0\n"
        "print('torch' in sys.modules)\n"
    )
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
    assert done.stdout.strip() == "False"
    assert (tmp_path / "out.csv").read_text().startswith("x,y")


def test_a_fifo_as_the_pairs_is_refused_not_waited_on(irep_file, tmp_path, capsys):
    """--pairs read as every stranger's file: a FIFO (which open() waits on forever for a
    writer) is one vcs error line."""
    import os

    scene = demo_scene("disk")
    obstacle = _write_png(tmp_path / "table.png", scene.observe(None, "obstacles"))
    fifo = tmp_path / "pairs.csv"
    os.mkfifo(fifo)
    argv = ["plan", str(irep_file), "--obstacle", obstacle, "--pairs", str(fifo)]
    code = main([*argv, "--out", str(tmp_path / "plans")])
    assert code == EXIT_BAD_INPUT
    err = capsys.readouterr().err.strip().splitlines()
    assert err[-1].startswith("vcs: error: ") and "not a regular file" in err[-1]
