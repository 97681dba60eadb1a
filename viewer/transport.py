"""Snapshots from the simulation process to the window's: the arrays through a file in shared
memory (/dev/shm), the rest (a few hundred bytes) through the connection between them.

A publication is the pickle (protocol 5) of (topology, moment). ``topology`` holds the fields a
SnapshotTaker shares between the snapshots of one model (:data:`TOPOLOGY_FIELDS`) and is sent only
when it changed; ``moment`` holds the rest. The pickle's out-of-band buffers (every contiguous NumPy
array) are written, in one system call, to a new file in :data:`SHARED_DIR`, so the sender never
waits for the receiver to read a megabyte through a socket; the message carries the pickle, the
file's path and the buffers' sizes. The receiver reads the file into one buffer and removes it at
once, and rebuilds the SceneSnapshot. It keeps the topology arrays and shares them between the
snapshots of one topology, as SnapshotTaker does, so the renderer and the torn-edge builder still
tell a topology change by identity. Where no file can be written (a full /dev/shm), the buffers
travel in the message itself.
"""

from __future__ import annotations

import os
import pickle
import tempfile
from dataclasses import fields
from pathlib import Path
from typing import Optional

import numpy as np

from warp_paper.viewer.snapshot import SceneSnapshot

__all__ = ["TOPOLOGY_FIELDS", "SHARED_DIR", "SnapshotSender", "SnapshotReceiver", "file_prefix", "write_shared",
           "take_shared"]

TOPOLOGY_FIELDS = ("node_rest_position", "tri_nodes", "edge_nodes", "node_toughness", "node_fixed",
                   "node_load", "crack_tips", "crack_edges", "edge_length")
"""The SceneSnapshot fields that change only with the model or the control (SnapshotTaker)."""

SHARED_DIR = Path("/dev/shm") if Path("/dev/shm").is_dir() else Path(tempfile.gettempdir())
"""Where the buffers' files go: memory (tmpfs) on Linux, the temporary directory elsewhere."""


def file_prefix(pid: int) -> str:
    """The name every buffer file of the sending process ``pid`` starts with."""
    return f"warp-paper-snapshot-{pid}-"


class SnapshotSender:
    """Packs snapshots into messages for one receiver, which must unpack every message, in order."""

    def __init__(self):
        self._sent_topology: Optional[np.ndarray] = None

    def pack(self, snap: SceneSnapshot) -> dict:
        topology = None
        if snap.tri_nodes is not self._sent_topology:
            topology = {name: getattr(snap, name) for name in TOPOLOGY_FIELDS}
        moment = {f.name: getattr(snap, f.name) for f in fields(snap) if f.name not in TOPOLOGY_FIELDS}
        buffers: list = []
        data = pickle.dumps((topology, moment), protocol=5, buffer_callback=buffers.append)
        raws = [b.raw() for b in buffers]
        message = {"data": data, "sizes": [raw.nbytes for raw in raws], "path": None, "inline": None}
        try:
            message["path"] = _write_file(raws)
        except OSError:  # no room for the file: the connection carries the buffers
            message["inline"] = b"".join(raws)
        self._sent_topology = snap.tri_nodes
        return message


def write_shared(payload: bytes) -> str:
    """The path of a new file in SHARED_DIR (named by this process, :func:`file_prefix`) holding
    ``payload``: a message too large to wait for in a socket's buffer. OSError where none can be
    written."""
    return _write_file([memoryview(payload)])


def take_shared(path: str) -> bytes:
    """The bytes of a :func:`write_shared` file, which is removed."""
    try:
        return Path(path).read_bytes()
    finally:
        os.unlink(path)


def _write_file(raws: list) -> str:
    fd, path = tempfile.mkstemp(prefix=file_prefix(os.getpid()), dir=SHARED_DIR)
    try:
        pending = [raw for raw in raws if raw.nbytes]
        while pending:
            written = os.writev(fd, pending)
            while pending and written >= pending[0].nbytes:
                written -= pending.pop(0).nbytes
            if pending and written:
                pending[0] = pending[0][written:]
    except OSError:
        os.close(fd)
        os.unlink(path)
        raise
    os.close(fd)
    return path


class SnapshotReceiver:
    """Unpacks the messages of one SnapshotSender into SceneSnapshots."""

    def __init__(self):
        self._topology: Optional[dict] = None

    def unpack(self, message: dict) -> SceneSnapshot:
        view = memoryview(_take_payload(message))
        buffers, start = [], 0
        for size in message["sizes"]:
            buffers.append(view[start:start + size])
            start += size
        topology, moment = pickle.loads(message["data"], buffers=buffers)
        if topology is not None:
            for value in topology.values():
                if isinstance(value, np.ndarray):
                    value.setflags(write=False)
            self._topology = topology
        if self._topology is None:
            raise RuntimeError("a snapshot arrived before the topology it refers to")
        return SceneSnapshot(**self._topology, **moment)

    @staticmethod
    def discard(message: dict) -> None:
        """Remove a message's file without reading it (messages left over at shutdown)."""
        if message.get("path"):
            Path(message["path"]).unlink(missing_ok=True)


def _take_payload(message: dict) -> bytearray:
    """The buffers' bytes, read from the message's file (then removed) or the message."""
    if message["path"] is None:
        return bytearray(message["inline"])
    payload = bytearray(sum(message["sizes"]))
    view, read = memoryview(payload), 0
    try:
        with open(message["path"], "rb", buffering=0) as f:
            while read < len(payload):
                count = f.readinto(view[read:])
                if not count:
                    raise RuntimeError(f"snapshot file {message['path']} held {read} of {len(payload)} bytes")
                read += count
    finally:
        os.unlink(message["path"])
    return payload
