"""What one ROS bag's reading may allocate: the shares of the memory budget, and the largest
frame and message any bag may hold.

A hostile bag declares sizes it does not have (a chunk of 4 GiB, a frame of 10^5 x 10^5
pixels) or packs a decompression bomb into a few kilobytes. Every reader of a bag
(:mod:`vcs.io.bags`, :mod:`vcs.io.bag_compression`, :mod:`vcs.io.bag_integrity`) asks
:class:`Budget` before it allocates, so that such a bag is refused with a
:class:`~vcs.errors.FileFormatError` saying how much it wanted instead of ending in a
``MemoryError`` or the out-of-memory killer.
"""

from __future__ import annotations

from dataclasses import dataclass

from vcs.errors import FileFormatError

__all__ = ["MAX_MESSAGE", "MAX_PIXELS", "Budget"]

#: The most pixels a frame may have: eight times the largest robot camera's (16 Mpx).
#: Beyond it a frame is a decompression bomb whatever the memory, and OpenCV refuses
#: 2**30 anyway.
MAX_PIXELS = 1 << 27
#: The most bytes one message may expand to: a frame of MAX_PIXELS in rgba8, and room for
#: its header.
MAX_MESSAGE = 4 * MAX_PIXELS + (1 << 20)


@dataclass(frozen=True)
class Budget:
    """The bytes one bag's reading may take (:func:`vcs.io.untrusted.memory_budget` when it
    starts): half for the frames kept, a quarter for one expanded message, chunk or picture
    being decoded, the rest for what rosbags and OpenCV hold beside them."""

    total: int

    @property
    def frames(self) -> int:
        return self.total // 2

    @property
    def one(self) -> int:
        return self.total // 4

    def check(self, what: str, need: int) -> None:
        if need > self.one:
            raise FileFormatError(
                f"{what} needs {need} bytes, more than the memory budget allows "
                f"({self.one} bytes, a quarter of the {self.total} this process may use)"
            )
