"""``vcs demo all``'s runner: case studies in worker processes, each caught on its own."""

from __future__ import annotations

import json

from vcs.app.demo_all import _start_order, default_jobs, run_demos


def test_cases_run_in_worker_processes_and_one_failing_costs_the_others_nothing(tmp_path):
    results = run_demos(
        ["trajectory", "no-such-robot", "disk"], tmp_path, jobs=2, n_sightings=300, progress=False
    )
    assert [r.name for r in results] == ["trajectory", "no-such-robot", "disk"]
    for r in (results[0], results[2]):
        assert r.failed is None and r.summary is not None
        assert r.summary["robot"] == r.name and r.summary["n_sightings"] == 300
        # The worker wrote the case's whole report where it was told to.
        written = json.loads((tmp_path / r.name / "summary.json").read_text())
        assert written["estimated_dof"] == r.summary["estimated_dof"]
        assert (tmp_path / r.name / "index.html").is_file()
    assert results[1].summary is None and "unknown demo" in (results[1].failed or "")


def test_the_longest_cases_start_first_and_jobs_fit_the_machine():
    assert _start_order(["disk", "mine", "panda", "arm2"]) == ["panda", "arm2", "disk", "mine"]
    assert default_jobs(1) == 1
    assert 1 <= default_jobs(8) <= 4
