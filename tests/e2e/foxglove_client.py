"""A Foxglove WebSocket client of the tests' own (the ``websockets`` package), speaking the
protocol of foxglove/ws-protocol's spec, ``foxglove.websocket.v1``: JSON ``serverInfo`` and
``advertise`` from the server, ``subscribe`` from the client, then binary message data frames
(opcode 1, subscription id u32, log time u64 ns, payload). foxglove-sdk 0.30 names the same
protocol ``foxglove.sdk.v1`` in the handshake, so the client offers both names.
"""

from __future__ import annotations

import asyncio
import json
import socket
import struct
import threading
import time
from dataclasses import dataclass, field
from typing import Any

import websockets

SUBPROTOCOLS = ["foxglove.websocket.v1", "foxglove.sdk.v1"]
MESSAGE_DATA = 1


@dataclass
class Received:
    """What a client heard, in order."""

    server_info: dict[str, Any] | None = None
    channels: dict[int, dict[str, Any]] = field(default_factory=dict)
    """Advertised channels by id (topic, schemaName, encoding, ...)."""
    messages: list[tuple[str, int, Any]] = field(default_factory=list)
    """(topic, log time in ns, decoded JSON) for every message data frame."""
    closed: bool = False

    def topics(self) -> dict[str, str]:
        return {c["topic"]: c["schemaName"] for c in self.channels.values()}

    def on(self, topic: str) -> list[tuple[int, Any]]:
        return [(ts, m) for t, ts, m in self.messages if t == topic]


class FoxgloveClient:
    """Connects (retrying until the server is up) and, in a thread of its own, subscribes to
    every channel advertised. ``read=False``: after subscribing it never reads again (a stuck
    client), leaving the socket to fill; its receive buffer is then the smallest the kernel
    allows, so the server's side backs up after some kilobytes, not megabytes."""

    def __init__(self, port: int, *, read: bool = True, channels: int = 5,
                 connect_timeout: float = 90.0) -> None:
        self.port = port
        self.url = f"ws://127.0.0.1:{port}"
        self.read = read
        self.channels = channels
        """Channels advertised before it counts as subscribed (a run's viewer has 5 or more)."""
        self.connect_timeout = connect_timeout
        self.got = Received()
        self.subscribed = threading.Event()
        self.error: BaseException | None = None
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)

    def start(self) -> FoxgloveClient:
        self._thread.start()
        return self

    def stop(self, timeout: float = 10.0) -> Received:
        self._stop.set()
        self._thread.join(timeout)
        return self.got

    def _run(self) -> None:
        try:
            asyncio.run(self._main())
        except BaseException as exc:  # noqa: BLE001 - handed to the test
            self.error = exc

    async def _connect(self) -> Any:
        end = time.monotonic() + self.connect_timeout
        while True:
            try:
                return await websockets.connect(  # no keepalive: a stuck one stays connected
                    self.url, subprotocols=SUBPROTOCOLS, proxy=None, compression=None,
                    max_size=None, max_queue=4, ping_interval=None, close_timeout=2,
                    sock=self._socket())
            except OSError:
                if time.monotonic() > end or self._stop.is_set():
                    raise
                await asyncio.sleep(0.2)

    def _socket(self) -> socket.socket:
        """A connected TCP socket (a small receive window, set before connecting, if stuck)."""
        sock = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
        try:
            if not self.read:
                sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4096)
            sock.connect(("127.0.0.1", self.port))
        except OSError:
            sock.close()
            raise
        return sock

    async def _main(self) -> None:
        ws = await self._connect()
        subs: dict[int, str] = {}
        try:
            while not self._stop.is_set():
                try:
                    frame = await asyncio.wait_for(ws.recv(), 0.2)
                except TimeoutError:
                    continue
                if isinstance(frame, str):
                    await self._control(ws, json.loads(frame), subs)
                elif frame[0] == MESSAGE_DATA:
                    sub, ts = struct.unpack_from("<IQ", frame, 1)
                    self.got.messages.append((subs[sub], ts, json.loads(frame[13:])))
                if not self.read and subs and self.subscribed.is_set():
                    await asyncio.to_thread(self._stop.wait)  # stuck: never read again
        except websockets.ConnectionClosed:
            self.got.closed = True
        finally:
            await ws.close()

    async def _control(self, ws: Any, msg: dict[str, Any], subs: dict[int, str]) -> None:
        if msg["op"] == "serverInfo":
            self.got.server_info = msg
        elif msg["op"] == "advertise":
            new = []
            for ch in msg["channels"]:
                self.got.channels[ch["id"]] = ch
                sub = len(subs) + 1
                subs[sub] = ch["topic"]
                new.append({"id": sub, "channelId": ch["id"]})
            await ws.send(json.dumps({"op": "subscribe", "subscriptions": new}))
            if len(self.got.channels) >= self.channels:
                self.subscribed.set()
