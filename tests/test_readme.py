"""The README's Python example runs as written."""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np

README = Path(__file__).resolve().parent.parent / "README.md"


def test_the_readme_example_runs(tmp_path, monkeypatch, capsys):
    blocks = re.findall(r"```python\n(.*?)```", README.read_text(), flags=re.S)
    assert blocks, "README has no python example"
    monkeypatch.chdir(tmp_path)  # it saves a file
    namespace: dict = {}
    exec(compile(blocks[0], "README.md", "exec"), namespace)  # noqa: S102
    path, room = namespace["path"], namespace["room"]
    assert namespace["irep"].dof == 2
    assert not any(room.collides(q) for q in path.q)
    np.testing.assert_allclose(path.q[-1], [0.8, 0.85], atol=0.02)
    assert (tmp_path / "disk.vcs").is_file()
