"""MCAP logs: JSON + JSON-schema channels, so Foxglove opens them as they are.

Log times are simulated time in nanoseconds. A writer flushes a chunk at least every
``flush_every`` simulated seconds, so a killed process leaves a file readable up to its last
flush; the reader reads such a truncated file up to the damage and says it was interrupted.
"""

from __future__ import annotations

import json
import math
from collections.abc import Iterable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from mcap.exceptions import McapError
from mcap.records import Channel, Message, Schema
from mcap.stream_reader import StreamReader
from mcap.writer import CompressionType, Writer

ANY_OBJECT: dict[str, Any] = {"type": "object"}
_COMPACT = json.JSONEncoder(separators=(",", ":"))
"""``json.dumps(obj, separators=(",", ":"))`` without building an encoder per record."""


def ns(t: float) -> int:
    return max(0, int(round(t * 1e9)))


def foxglove_time(t: float) -> dict[str, int]:
    sec = math.floor(t)
    return {"sec": int(sec), "nsec": int(round((t - sec) * 1e9)) % 1_000_000_000}


def schema_name_of(topic: str, name: str = "") -> str:
    """The schema name of a channel: ``name``, or one made from the topic (``world.poses``)."""
    return name or topic.strip("/").replace("/", ".")


def instance_path(out_dir: str | Path, stem: str, restart: bool) -> Path:
    """``stem.mcap`` for a first instance; for a restarted one the first free
    ``stem.<n>.mcap`` (n = 1, 2, ...), so a restart never overwrites an earlier log."""
    out_dir = Path(out_dir)
    if not restart:
        return out_dir / f"{stem}.mcap"
    n = 1
    while (out_dir / f"{stem}.{n}.mcap").exists():
        n += 1
    return out_dir / f"{stem}.{n}.mcap"


def instance_paths(out_dir: str | Path, stem: str) -> list[Path]:
    """Every instance's log of ``stem`` that exists, in start order (see instance_path)."""
    out_dir = Path(out_dir)
    later = []
    for p in out_dir.glob(f"{stem}.*.mcap"):
        n = p.name[len(stem) + 1:-len(".mcap")]
        if n.isdigit():
            later.append((int(n), p))
    first = out_dir / f"{stem}.mcap"
    return ([first] if first.exists() else []) + [p for _, p in sorted(later)]


class McapLog:
    """An MCAP file of JSON messages; one channel per topic, registered on first use."""

    def __init__(self, path: str | Path, *, flush_every: float = 2.0,
                 metadata: dict[str, str] | None = None) -> None:
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._file = open(self.path, "wb")  # noqa: SIM115 - closed in close()
        self._writer = Writer(self._file, compression=CompressionType.ZSTD,
                              chunk_size=512 * 1024)
        self._writer.start(profile="", library="swarm-explore")
        if metadata:
            self._writer.add_metadata("run", {k: str(v) for k, v in metadata.items()})
        self._channels: dict[str, int] = {}
        self._flush_every = flush_every
        self._last_flush = 0.0
        self._seq = 0
        self.closed = False

    def channel(self, topic: str, schema_name: str = "", schema: dict[str, Any] | None = None,
                ) -> int:
        cid = self._channels.get(topic)
        if cid is None:
            sid = self._writer.register_schema(
                name=schema_name_of(topic, schema_name),
                encoding="jsonschema",
                data=json.dumps(schema or ANY_OBJECT).encode(),
            )
            cid = self._writer.register_channel(topic=topic, message_encoding="json",
                                                schema_id=sid)
            self._channels[topic] = cid
        return cid

    def write(self, topic: str, t: float, obj: dict[str, Any], schema_name: str = "",
              schema: dict[str, Any] | None = None) -> None:
        if self.closed:
            return
        cid = self.channel(topic, schema_name, schema)
        self._seq += 1
        self._writer.add_message(channel_id=cid, log_time=ns(t), publish_time=ns(t),
                                 data=_COMPACT.encode(obj).encode(),
                                 sequence=self._seq)
        if t - self._last_flush >= self._flush_every:
            self.flush()
            self._last_flush = t

    def flush(self) -> None:
        if not self.closed:
            self._writer.flush()

    def close(self) -> None:
        if self.closed:
            return
        self.closed = True
        self._writer.finish()
        self._file.close()

    def __enter__(self) -> McapLog:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


@dataclass(frozen=True)
class Record:
    topic: str
    t: float
    data: dict[str, Any]


class LogReader:
    """Reads every JSON message of a file in order; tolerates a truncated tail."""

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)
        self.interrupted = False
        """True when the file ended without its footer (the writer did not finish)."""
        self.error: str | None = None
        self.last_t: float | None = None
        """Log time of the last message read, of any topic (after ``records`` has run)."""

    def records(self, topics: Iterable[str] | None = None) -> Iterator[Record]:
        wanted = set(topics) if topics is not None else None
        channels: dict[int, str] = {}
        finished = False
        with open(self.path, "rb") as f:
            reader = StreamReader(f, skip_magic=False)
            try:
                for rec in reader.records:
                    if isinstance(rec, Channel):
                        channels[rec.id] = rec.topic
                    elif isinstance(rec, Message):
                        t = rec.log_time / 1e9
                        self.last_t = t if self.last_t is None else max(self.last_t, t)
                        topic = channels.get(rec.channel_id, "")
                        if wanted is None or topic in wanted:
                            yield Record(topic, t, json.loads(rec.data))
                    elif isinstance(rec, Schema):
                        continue
                    elif type(rec).__name__ == "Footer":
                        finished = True
            except (McapError, EOFError, ValueError, OSError) as exc:
                self.error = f"{type(exc).__name__}: {exc}"
        self.interrupted = not finished

    def metadata(self) -> dict[str, str]:
        out: dict[str, str] = {}
        with open(self.path, "rb") as f:
            try:
                for rec in StreamReader(f).records:
                    if type(rec).__name__ == "Metadata":
                        out.update(rec.metadata)  # type: ignore[attr-defined]
            except (McapError, EOFError, ValueError, OSError):
                pass
        return out


# --------------------------------------------------------------------------- Foxglove helpers
# Foxglove's 3D panel recognises these schema names; the JSON layouts follow its schemas.

SCENE_UPDATE = "foxglove.SceneUpdate"
POSES_IN_FRAME = "foxglove.PosesInFrame"
GRID = "foxglove.Grid"


UAV_PALETTE: tuple[tuple[float, float, float], ...] = (
    (0.12, 0.47, 0.71),
    (1.0, 0.5, 0.05),
    (0.17, 0.63, 0.17),
    (0.84, 0.15, 0.16),
    (0.58, 0.4, 0.74),
    (0.55, 0.34, 0.29),
    (0.89, 0.47, 0.76),
    (0.5, 0.5, 0.5),
    (0.74, 0.74, 0.13),
    (0.09, 0.75, 0.81),
)
"""One colour per UAV (matplotlib's tab10), the same in every scene and plot of a run."""


def uav_rgb(uav: int) -> tuple[float, float, float]:
    return UAV_PALETTE[uav % len(UAV_PALETTE)]


def color(r: float, g: float, b: float, a: float = 1.0) -> dict[str, float]:
    return {"r": r, "g": g, "b": b, "a": a}


def pose(position: Iterable[float], yaw: float = 0.0) -> dict[str, Any]:
    x, y, z = (float(v) for v in position)
    return {"position": {"x": x, "y": y, "z": z},
            "orientation": {"x": 0.0, "y": 0.0, "z": math.sin(yaw / 2), "w": math.cos(yaw / 2)}}


def cube(position: Iterable[float], size: Iterable[float], rgba: dict[str, float],
         yaw: float = 0.0) -> dict[str, Any]:
    sx, sy, sz = (float(v) for v in size)
    return {"pose": pose(position, yaw), "size": {"x": sx, "y": sy, "z": sz}, "color": rgba}


def sphere(position: Iterable[float], diameter: float, rgba: dict[str, float]) -> dict[str, Any]:
    d = float(diameter)
    return {"pose": pose(position), "size": {"x": d, "y": d, "z": d}, "color": rgba}


def line_list(points: Iterable[Iterable[float]], rgba: dict[str, float], thickness: float = 0.05,
              ) -> dict[str, Any]:
    """Pairs of points, each pair one segment (foxglove LineType LINE_LIST = 2)."""
    pts = [{"x": float(p[0]), "y": float(p[1]), "z": float(p[2])} for p in points]  # type: ignore[index]
    return {"type": 2, "pose": pose((0, 0, 0)), "thickness": thickness, "scale_invariant": False,
            "points": pts, "color": rgba, "colors": [], "indices": []}


def entity(entity_id: str, t: float, *, frame: str = "world", cubes: list | None = None,
           spheres: list | None = None, lines: list | None = None) -> dict[str, Any]:
    return {"timestamp": foxglove_time(t), "frame_id": frame, "id": entity_id,
            "lifetime": {"sec": 0, "nsec": 0}, "frame_locked": False, "metadata": [],
            "arrows": [], "cubes": cubes or [], "spheres": spheres or [], "cylinders": [],
            "lines": lines or [], "triangles": [], "texts": [], "models": []}


def scene_update(entities: list[dict[str, Any]]) -> dict[str, Any]:
    return {"deletions": [], "entities": entities}


def poses_in_frame(t: float, positions: Iterable[Iterable[float]], frame: str = "world",
                   ) -> dict[str, Any]:
    return {"timestamp": foxglove_time(t), "frame_id": frame,
            "poses": [pose(p) for p in positions]}
