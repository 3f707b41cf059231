"""One private pybullet physics server per scene, and finding URDF files.

pybullet keeps its servers in the process: a ``DIRECT`` client is a whole simulated world of its
own, addressed by the ``physicsClientId`` that every call here passes, so that several scenes in
one process never see each other's bodies (pybullet's calls without it go to client 0, which
would be whichever scene connected first). Processes share nothing at all: each builds its own
server (a pickled scene is rebuilt, :meth:`vcs.world.urdf.UrdfScene.__setstate__`).
"""

from __future__ import annotations

import os
import threading
import weakref
from pathlib import Path
from typing import Any

from vcs.errors import InputError, MissingDependencyError

__all__ = ["Session", "import_pybullet", "find_urdf"]

INSTALL_HINT = "python3 -m pip install 'visual-cspace[urdf]' (or: python3 -m pip install pybullet)"


def import_pybullet() -> Any:
    """pybullet, imported on first use: it is an optional dependency (the ``urdf`` extra)."""
    try:
        import pybullet
    except ImportError as exc:
        raise MissingDependencyError(f"URDF robots need pybullet: {INSTALL_HINT}") from exc
    return pybullet


def data_path() -> Path:
    """The folder of pybullet_data, the models that ship with pybullet (Panda, xArm, KUKA...)."""
    try:
        import pybullet_data
    except ImportError as exc:
        raise MissingDependencyError(f"URDF robots need pybullet: {INSTALL_HINT}") from exc
    return Path(pybullet_data.getDataPath())


def find_urdf(urdf: str | os.PathLike[str]) -> Path:
    """The URDF file ``urdf`` names: a path, or else a path inside pybullet_data
    (``"franka_panda/panda.urdf"``).

    Raises
    ------
    InputError
        Neither exists.
    """
    path = Path(urdf).expanduser()
    if path.is_file():
        return path.resolve()
    bundled = data_path() / path
    if bundled.is_file():
        return bundled
    raise InputError(f"no URDF file {str(urdf)!r}, neither as a path nor in pybullet_data")


def _disconnect(pb: Any, client: int) -> None:
    try:
        pb.disconnect(physicsClientId=client)
    except pb.error:
        pass  # already gone (interpreter shutting down)


class Session:
    """A ``DIRECT`` pybullet client: an in-process physics server with no window.

    Attributes
    ----------
    pb : module
        pybullet.
    client : int
        The ``physicsClientId`` to pass to every call.
    lock : threading.Lock
        Held while a pose is set and looked at or collided: a server holds one pose of each
        body, so two threads must not interleave their moves on the same scene.
    """

    def __init__(self) -> None:
        self.pb = import_pybullet()
        self.client = int(self.pb.connect(self.pb.DIRECT))
        if self.client < 0:
            raise InputError("pybullet could not start a DIRECT physics server")
        self.pb.setAdditionalSearchPath(str(data_path()), physicsClientId=self.client)
        self.lock = threading.Lock()
        # The server lives as long as the session object: a scene dropped is a server freed.
        self._finalizer = weakref.finalize(self, _disconnect, self.pb, self.client)

    def call(self, name: str, *args: Any, **kwargs: Any) -> Any:
        """``pybullet.<name>(*args, **kwargs)`` on this session's server."""
        return getattr(self.pb, name)(*args, physicsClientId=self.client, **kwargs)

    def close(self) -> None:
        """Free the server now (it is freed anyway when the session is collected)."""
        self._finalizer()
