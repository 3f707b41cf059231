"""The message types the bag reader takes, the fields it reads of them, and the check that a
bag's own definitions of them have those fields.

A ROS 2 bag (and every ROS 1 bag) carries the definitions of its message types, and rosbags
deserialises with the bag's definition, not the standard one. A hostile bag may define
``sensor_msgs/msg/Image`` without ``header``, or with ``data`` as a string, so that the reader
would meet an ``AttributeError`` or a wrong type deep inside its loop. :func:`check_types`
refuses such a bag, as a :class:`~vcs.errors.FileFormatError`, before a message is read.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

from vcs.errors import FileFormatError

if TYPE_CHECKING:
    from rosbags.highlevel import AnyReader
    from rosbags.interfaces import Connection

__all__ = ["COMPRESSED_IMAGE", "IMAGE", "JOINT_STATE", "check_types"]

IMAGE = "sensor_msgs/msg/Image"
COMPRESSED_IMAGE = "sensor_msgs/msg/CompressedImage"
JOINT_STATE = "sensor_msgs/msg/JointState"

#: The fields the reader takes of each message type, and the types it takes them as:
#: ``T[]`` is a sequence or array of ``T``.
_FIELDS: dict[str, dict[str, tuple[str, ...]]] = {
    "builtin_interfaces/msg/Time": {"sec": ("int32", "uint32"), "nanosec": ("uint32", "int32")},
    "std_msgs/msg/Header": {"stamp": ("builtin_interfaces/msg/Time",)},
    IMAGE: {
        "header": ("std_msgs/msg/Header",),
        "height": ("uint32",),
        "width": ("uint32",),
        "encoding": ("string",),
        "step": ("uint32",),
        "data": ("uint8[]",),
    },
    COMPRESSED_IMAGE: {
        "header": ("std_msgs/msg/Header",),
        "format": ("string",),
        "data": ("uint8[]",),
    },
    JOINT_STATE: {
        "header": ("std_msgs/msg/Header",),
        "name": ("string[]",),
        "position": ("float64[]",),
    },
}


def check_types(reader: AnyReader, connections: list[Connection]) -> None:
    """Refuse message types whose definition (the bag's own, or rosbags' default) lacks a
    field the reader takes, or gives it another type."""
    fielddefs = reader.typestore.fielddefs
    todo = sorted({c.msgtype for c in connections})
    seen: set[str] = set()
    while todo:
        msgtype = todo.pop()
        if msgtype in seen:
            continue
        seen.add(msgtype)
        if msgtype not in fielddefs:
            raise FileFormatError(f"defines no message type {msgtype}, yet has messages of it")
        fields = dict(fielddefs[msgtype][1])
        for name, allowed in _FIELDS.get(msgtype, {}).items():
            if name not in fields:
                raise FileFormatError(f"defines {msgtype} without its field {name!r}")
            kind = _kind(fields[name])
            if kind not in allowed:
                raise FileFormatError(
                    f"defines {msgtype} with {name!r} of type {kind}, not {' or '.join(allowed)}"
                )
            if kind in _FIELDS:
                todo.append(kind)


def _kind(spec: Any) -> str:
    """A field's type as ``.msg`` writes it (``uint8[]``, ``std_msgs/msg/Header``)."""
    from rosbags.interfaces import Nodetype

    node, detail = spec
    if node == Nodetype.BASE:
        return str(detail[0])
    if node == Nodetype.NAME:
        return str(detail)
    if node in (Nodetype.ARRAY, Nodetype.SEQUENCE):
        return _kind(detail[0]) + "[]"
    return str(node)
