"""Progress bars: every step of ``discover`` named on a terminal, nothing off one."""

from __future__ import annotations

import fcntl
import os
import struct
import subprocess
import sys
import termios
import threading

_DISCOVER = (
    "import vcs\n"
    "s = vcs.sample(vcs.demo_scene('arm2', obstacles=False), 300, seed=0, progress=False)\n"
    "vcs.discover(s.images, s.q, max_epochs=20)\n"
)


def _stderr_on_a_terminal(code: str) -> str:
    """What ``python -c code`` writes to its stderr when that is a pseudo-terminal."""
    master, slave = os.openpty()
    # A new pseudo-terminal is 0 columns wide, and tqdm draws nothing in 0 columns.
    fcntl.ioctl(slave, termios.TIOCSWINSZ, struct.pack("HHHH", 40, 160, 0, 0))
    proc = subprocess.Popen(
        [sys.executable, "-c", code],
        stdout=subprocess.DEVNULL,
        stderr=slave,
        stdin=subprocess.DEVNULL,
    )
    os.close(slave)
    chunks: list[bytes] = []

    def read() -> None:  # drained as it comes, or a full terminal buffer would stall the child
        while True:
            try:
                data = os.read(master, 65536)
            except OSError:  # the child closed its end
                return
            if not data:
                return
            chunks.append(data)

    reader = threading.Thread(target=read)
    reader.start()
    assert proc.wait(timeout=600) == 0
    reader.join(timeout=30)
    os.close(master)
    return b"".join(chunks).decode("utf-8", "replace")


def test_discover_names_each_step_and_its_inner_stages_on_a_terminal():
    err = _stderr_on_a_terminal(_DISCOVER)
    for bar in ("discover", "Isomap", "geodesics", "DOF", "smoothing", "maps"):
        assert f"{bar}:" in err, bar
    for stage in (
        "silhouettes",
        "nearest neighbours",
        "double-centred eigendecomposition",
        "residual variance",
        "local estimates",
        "tangent planes",
        "visual query",
        "joint fidelity",
    ):
        assert stage in err, stage


def test_discover_draws_no_bar_when_stderr_is_not_a_terminal():
    proc = subprocess.run(
        [sys.executable, "-c", _DISCOVER], capture_output=True, text=True, timeout=600, check=True
    )
    assert "discover:" not in proc.stderr and "geodesics" not in proc.stderr
