"""The report a person reads: a real (small) demo run's page, read back as a browser would,
one section per stage with its pictures and sentences; and the words the report puts on the
planner's codes and the estimators' evidence."""

from __future__ import annotations

import json
import re

import cv2
import numpy as np
import pytest
from report_pages import read_page

from vcs.app.demo import run_demo
from vcs.app.report import filmstrip
from vcs.app.report.story import Figure, Section, write_story
from vcs.app.report.words import REFUSAL_SENTENCES, dof_sentences, failure_sentences
from vcs.errors import InputError, PlanReason
from vcs.space.dimension import estimate_dof
from vcs.world import demo_scene, sample

#: The demo page's sections, in the order of the paper's pipeline.
DEMO_SECTIONS = [
    "sightings",
    "dof",
    "vcs",
    "distinguishability",
    "figure6",
    "obstacle",
    "roadmap",
    "execution",
    "trials",
]


@pytest.fixture(scope="module")
def demo_run(tmp_path_factory):
    """The disk demo, small: 400 sightings and 5 epochs of figure 6 (about 15 s)."""
    out = tmp_path_factory.mktemp("demo")
    summary = run_demo("disk", out, n_sightings=400, figure6_epochs=5, progress=False, log=print)
    return out, summary


def test_the_demo_page_has_one_section_per_stage_with_pictures_that_load(demo_run):
    out, summary = demo_run
    page = read_page(out / "index.html")  # every picture exists and decodes; every caption
    assert page.order == DEMO_SECTIONS
    for key in DEMO_SECTIONS:
        assert page.sections[key].images, f"section {key} shows no picture"
    # Each picture on the page is a file the run wrote, shown once.
    assert len(set(page.images)) == len(page.images)
    for name in ("sightings.png", "scree.png", "vcs-joints.png", "distinguishability.png"):
        assert name in page.images
    for name in ("figure6.png", "obstacle.png", "vcs.png", "filmstrip.png", "execution.gif"):
        assert name in page.images
    assert "trials.png" in page.images
    # The page leads with sentences, not dotted keys; the numbers are in summary.json, linked.
    visible = re.sub(r"<[^>]*>", " ", page.text)
    assert not re.search(r"\b(trials|fidelity|figure6|roadmap|plan|seconds)\.[a-z_]+", visible)
    assert "summary.json" in page.links and "path.csv" in page.links
    numbers = json.loads((out / "summary.json").read_text())
    assert numbers["trials"] == json.loads(json.dumps(summary["trials"]))
    assert set(numbers["seconds"]) >= {"discover", "figure6", "report"}
    assert f"found {summary['estimated_dof']} degrees of freedom" in page.lead


def test_the_demo_page_says_what_each_stage_found(demo_run):
    out, summary = demo_run
    page = read_page(out / "index.html")
    s = page.sections
    assert f"{summary['n_sightings']} random poses" in s["sightings"].text
    assert f"the simulated robot has {summary['true_dof']}" in s["dof"].text
    assert "The estimators say:" in s["dof"].text  # the evidence was read, not pasted
    # The fidelity table: one row per joint, its verdict as the record says.
    (table,) = s["vcs"].tables
    rows = {r[0]: r for r in table[1:]}
    assert set(rows) == set(summary["joints"])
    for joint, record in summary["fidelity"].items():
        assert rows[joint][1] == ("yes" if record["resolved"] else "NO")
        assert f"{100 * record['query_share']:.2g}%" in rows[joint][2]
    # Figure 6's table: each joint's error from either learner, as the summary has them.
    (f6,) = s["figure6"].tables
    assert [r[0] for r in f6[1:]] == list(summary["joints"])
    for row, image, vcs in zip(
        f6[1:],
        summary["figure6"]["image_rmse_per_joint"],
        summary["figure6"]["vcs_rmse_per_joint"],
        strict=True,
    ):
        assert row[1:] == [f"{image:.3g}", f"{vcs:.3g}"]
    verdict = "Visually distinguishable" if summary["distinguishable"] else "NOT visually"
    assert s["distinguishability"].text.startswith(verdict)
    deleted = summary["roadmap"]["nodes"] - summary["roadmap"]["kept"]
    assert f"deleted {deleted} of the {summary['roadmap']['nodes']} nodes" in s["roadmap"].text
    free = "collision-free" if summary["plan"]["execution_collision_free"] else "COLLIDING"
    assert f"finds it {free}" in s["execution"].text
    # Failures counted by reason, in words: the counts are the summary's.
    for reason, n in summary["trials"]["failures"].items():
        noun = "plan" if n == 1 else "plans"
        assert f"{n} {noun} refused: {REFUSAL_SENTENCES[PlanReason(reason)]}." in (s["trials"].text)
    assert f"{summary['trials']['found']} planned" in s["trials"].text


def test_the_execution_filmstrip_has_captions_under_its_frames(demo_run):
    out, summary = demo_run
    strip = cv2.imread(str(out / "filmstrip.png"))
    h = demo_scene("disk").image_shape[0] * 2  # the filmstrip's default scale
    band = strip[h:]
    assert band.shape[0] >= 20, "no caption band under the frames"
    assert band.min() < 128  # dark text on the white band
    # Two lines (step, then q): ink in the band's upper and lower halves.
    half = band.shape[0] // 2
    assert band[:half].min() < 128 and band[half:].min() < 128


def test_every_plan_reason_has_a_sentence():
    assert set(REFUSAL_SENTENCES) == set(PlanReason)
    lines = failure_sentences({"start_blocked": 3, "disconnected": 1, "goal_blocked": 0})
    assert lines == [
        "3 plans refused: the start pose's pictures overlap an obstacle (or are hidden by one) "
        "in every view.",
        "1 plan refused: at this resolution and margin, no motion the planner checked joins the "
        "start's free region to the goal's.",
    ]
    assert failure_sentences({"bad_input": 2}) == [
        "2 pairs not planned: the row could not be read."
    ]
    for bad in ({"no_such_reason": 1}, {"start_blocked": -1}, {"start_blocked": 1.5}):
        with pytest.raises(InputError):
            failure_sentences(bad)


def test_the_estimators_evidence_in_words():
    # A real estimate's evidence, on the 2-DOF disk: every estimator's reading is named.
    s = sample(demo_scene("disk", obstacles=False), 300, seed=1, progress=False)
    estimate = estimate_dof(s.images)
    words = " ".join(dof_sentences(estimate.evidence, estimate.dof))
    for reading in ("TwoNN", "maximum-likelihood", "local PCA", "residual variance"):
        assert reading in words
    for name, value in estimate.estimates.items():
        if name != "residual_variance" and np.isfinite(value):
            assert f"reads {value:.2f}" in words
    # A dissenting estimator is named; evidence in another form is kept as it is.
    evidence = (
        "twonn 2.61 -> 2.55 (votes 3); mle 1.96 -> 1.96 (votes 2); local_pca 2.01 -> 2.01 "
        "(votes 2); residual-variance elbow 2 (RV 0.5 0.001); disagree with dof=2: twonn=3"
    )
    assert dof_sentences(evidence, 2)[1] == "TwoNN disagrees with the chosen DOF 2."
    assert dof_sentences("dof = 3 given", 3) == ["DOF 3: dof = 3 given."]


def test_filmstrip_captions_wrap_within_their_frame(tmp_path):
    images = np.full((3, 8, 20, 3), 90, np.uint8)
    one = cv2.imread(str(filmstrip(images, tmp_path / "a.png", captions=["s"] * 3)))
    two = cv2.imread(str(filmstrip(images, tmp_path / "b.png", captions=["s\nt"] * 3)))
    long = ["q 0.11 0.22 0.33 0.44 0.55 0.66"] * 3  # wider than a 40-pixel frame
    wrapped = cv2.imread(str(filmstrip(images, tmp_path / "c.png", captions=long)))
    assert two.shape[0] > one.shape[0] and wrapped.shape[0] > two.shape[0]
    # No caption runs into its neighbour: the separators stay white down the band.
    for sep in (40, 82):
        assert np.all(wrapped[16:, sep : sep + 2] == 255)


def test_write_story_refuses_what_would_break_the_page(tmp_path):
    pic = filmstrip(np.zeros((2, 16, 16, 3), np.uint8), tmp_path / "p.png")
    ok = Section("a", "A <b>", ["x & y"], [Figure(pic, "cap <i>")])
    page = write_story(tmp_path, title="t", lead=["l"], sections=[ok])
    text = page.read_text()
    assert "A &lt;b&gt;" in text and "x &amp; y" in text and "cap &lt;i&gt;" in text
    read_page(page)
    for sections in (
        [ok, ok],  # one key twice
        [Section("b", "B", ["s"], [Figure(tmp_path / "missing.png", "c")])],
        [Section("c", "C", ["s"], [Figure(tmp_path.parent / "outside.png", "c")])],
    ):
        page.unlink(missing_ok=True)
        with pytest.raises(InputError):
            write_story(tmp_path, title="t", lead=["l"], sections=sections)
        assert not page.exists()
