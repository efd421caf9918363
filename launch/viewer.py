"""``swarm view``: a running swarm, live in Foxglove, over the Foxglove WebSocket protocol.

The viewer is one more Zenoh client of the run (user ``view``): it subscribes to the visual
streams the world, netem and the agents publish while its liveliness token stands
(swarm/viewfeed.py), and forwards each record, as it is, to a Foxglove WebSocket server
(foxglove-sdk) on the record's MCAP topic and schema name, so one layout
(docs/foxglove-layout.json) serves live and recorded runs. It advertises every topic at once
and declares its token only while a Foxglove client is subscribed to one, so a viewer nobody
watches costs the run nothing. It never answers anything: the lockstep neither waits for it
nor knows it is there, a slow Foxglove client only loses records (the SDK drops the oldest it
has queued for that client) and a viewer that dies takes nothing with it.
"""

from __future__ import annotations

import os
import sys
import threading
import time
from collections.abc import Callable
from importlib.util import find_spec
from typing import TYPE_CHECKING

import typer

from swarm import logs, wire
from swarm.cliutil import fail, load_scenario
from swarm.config import ZenohSettings
from swarm.keys import Keys
from swarm.lockstep import WorldWatch
from swarm.viewfeed import live_channels

if TYPE_CHECKING:
    import foxglove
    from foxglove.websocket import ChannelView, Client, WebSocketServer

    from swarm.transport import Bus

INSTALL_HINT = "pip install -e '.[view]' (the foxglove-sdk package)"
DEFAULT_PORT = 8765
DEFAULT_HOST = "127.0.0.1"
STOP_WAIT = 2.0
"""Wall seconds the viewer waits for its WebSocket server to stop before it exits anyway."""


def available() -> bool:
    """Whether foxglove-sdk is installed (it is the ``[view]`` extra)."""
    return find_spec("foxglove") is not None


def stop_server(server: WebSocketServer, wait: float = STOP_WAIT) -> bool:
    """Stop ``server``, waiting at most ``wait`` s: the SDK's stop flushes what it queued for
    each client, and for a client that stopped reading it gives up only after ~50 s. The
    process may exit with the stop under way (its thread is a daemon). True if it finished."""
    stopping = threading.Thread(target=server.stop, name="foxglove-stop", daemon=True)
    stopping.start()
    stopping.join(wait)
    return not stopping.is_alive()


class ViewerError(RuntimeError):
    """The WebSocket server would not start (e.g. its port is taken): the message says why."""


class Viewer:
    """Zenoh in, Foxglove WebSocket out, for one run."""

    def __init__(self, settings: ZenohSettings, run: str, agents: int, *,
                 host: str = DEFAULT_HOST, port: int = DEFAULT_PORT,
                 echo: Callable[[str], None] | None = None) -> None:
        self.settings = settings
        self.agents = agents
        self.keys = Keys(run)
        self.host, self.port = host, port
        self.echo = echo or (lambda msg: print(msg, file=sys.stderr, flush=True))
        self.forwarded = 0
        self.forwarded_bytes = 0
        """Records forwarded, and their payload bytes (the last line of its log says both)."""
        self.tokens = 0
        """Liveliness tokens declared so far (one per stretch of time with a client)."""
        self.stop_reason = ""
        self._lock = threading.Lock()
        self._context: foxglove.Context | None = None
        self._channels: dict[str, foxglove.Channel] = {}
        self._latched: dict[str, bytes] = {}
        """Per topic, the last latched record (the walls): every newly subscribed client gets it."""
        self._resend: set[str] = set()
        self._subscriptions: set[tuple[int, int]] = set()
        """(client, channel) pairs subscribed now: the token stands while there are any."""
        self._now = 0.0
        """The latest simulated time forwarded (the server's clock)."""
        self._world = WorldWatch()

    # ------------------------------------------------------------------ running
    def serve(self, stop: threading.Event) -> str:
        """Until the run stops, its world is gone, or ``stop`` is set; returns why."""
        import foxglove
        from foxglove.websocket import Capability, ServerListener

        from swarm.transport import Bus

        viewer = self

        class Listener(ServerListener):  # the protocol's defaults, but for subscriptions
            def on_subscribe(self, client: Client, channel: ChannelView) -> None:
                viewer.on_subscribe(client, channel)

            def on_unsubscribe(self, client: Client, channel: ChannelView) -> None:
                viewer.on_unsubscribe(client, channel)

        self._context = foxglove.Context()
        try:
            server = foxglove.start_server(
                name=f"swarm-explore {self.keys.run}", host=self.host, port=self.port,
                context=self._context, capabilities=[Capability.Time],
                server_listener=Listener())
        except RuntimeError as exc:
            raise ViewerError(f"cannot serve on {self.host}:{self.port}: {exc}") from None
        self.port = server.port
        with self._lock:
            for topic, schema in live_channels(self.agents).items():
                self._channel(topic, schema)
        bus = Bus(self.settings, self.keys, "view")
        try:
            for key in self.keys.view_streams():
                bus.subscribe(key, self._on_view, expect=wire.View)
            bus.subscribe(self.keys.stop, self._on_stop, expect=wire.Stop)
            bus.watch_alive(self._on_alive)
            self.echo(f"view: run {self.keys.run} on ws://{self.host}:{self.port} "
                      f"(Foxglove: open connection, Foxglove WebSocket; layout "
                      f"docs/foxglove-layout.json) {server.app_url() or ''}")
            return self._loop(server, bus, stop)
        finally:
            stop_server(server)
            bus.close()

    def _loop(self, server: WebSocketServer, bus: Bus, stop: threading.Event) -> str:
        sent_time = -1.0
        token = None
        while not stop.wait(0.1):
            if self.stop_reason:
                return f"the run stopped ({self.stop_reason})"
            if self._world.lost(time.monotonic()):
                return "the world process is gone"
            watched = self.watched
            if watched and token is None:  # a client came: the owners start their streams
                token = bus.announce("view", f"{os.getpid()}-{self.tokens}")
                self.tokens += 1
            elif not watched and token is not None:  # the last one went: they stop
                bus.withdraw(token)
                token = None
            self._resend_latched()
            if self._now != sent_time:
                sent_time = self._now
                server.broadcast_time(logs.ns(sent_time))
        return "signal"

    # ------------------------------------------------------------------ Zenoh side
    def _on_view(self, _key: str, msg: wire.View) -> None:
        with self._lock:
            channel = self._channel(msg.topic, msg.schema)
            if msg.latched:
                self._latched[msg.topic] = msg.data
            self._now = max(self._now, msg.t)
            when = self._now if msg.latched else msg.t
            self.forwarded += 1
            self.forwarded_bytes += len(msg.data)
        channel.log(msg.data, log_time=logs.ns(when))

    def _on_stop(self, _key: str, msg: wire.Stop) -> None:
        self.stop_reason = msg.reason

    def _on_alive(self, role: str, _instance: str, alive: bool) -> None:
        if role == "world":
            self._world.on_token(alive, time.monotonic())

    def _channel(self, topic: str, schema: str) -> foxglove.Channel:
        """The topic's channel, advertised to clients once made (call under the lock)."""
        import foxglove

        channel = self._channels.get(topic)
        if channel is None:
            channel = self._channels[topic] = foxglove.Channel(
                topic, message_encoding="json", context=self._context,
                schema=foxglove.Schema(name=schema, encoding="jsonschema",
                                       data=b'{"type":"object"}'))
        return channel

    # ------------------------------------------------------------------ Foxglove side
    @property
    def watched(self) -> bool:
        """Whether a Foxglove client is subscribed to anything."""
        with self._lock:
            return bool(self._subscriptions)

    def on_subscribe(self, client: Client, channel: ChannelView) -> None:
        """A client subscribed: it gets the topic's latched record from the main loop (not
        from here, the server's own thread)."""
        with self._lock:
            self._subscriptions.add((client.id, channel.id))
            if channel.topic in self._latched:
                self._resend.add(channel.topic)

    def on_unsubscribe(self, client: Client, channel: ChannelView) -> None:
        """A client unsubscribed or went (the SDK unsubscribes all its channels)."""
        with self._lock:
            self._subscriptions.discard((client.id, channel.id))

    def _resend_latched(self) -> None:
        with self._lock:
            todo = [(self._channels[t], self._latched[t]) for t in sorted(self._resend)]
            self._resend.clear()
            when = self._now
        for channel, data in todo:
            channel.log(data, log_time=logs.ns(when))


# --------------------------------------------------------------------------- the command

def view_command(
    connect: list[str] = typer.Option([], "--connect", help="The run's Zenoh router, e.g. "
                                      "tcp/ROUTER:7447 (repeatable)."),
    run: str = typer.Option(None, "--run", help="Run id (default: the scenario's run.id)."),
    scenario: str = typer.Option(None, "--scenario", help="Scenario TOML: its zenoh "
                                 "credentials and TLS, its run.agents, e.g. a run's "
                                 "config.toml."),
    agents: int = typer.Option(None, "--agents", "-n", help="UAVs whose graphs to advertise "
                               "(default: the scenario's run.agents)."),
    view_port: int = typer.Option(DEFAULT_PORT, "--view-port",
                                  help="Foxglove WebSocket port (0: any free one)."),
    view_host: str = typer.Option(DEFAULT_HOST, "--view-host", help="Address to serve on."),
) -> None:
    """Serve a running swarm to Foxglove (WebSocket) until the run ends."""
    from swarm.config import ConfigError
    from swarm.keys import check_run_id
    from swarm.process import stop_on_signals
    from swarm.transport import TransportError

    if not available():
        fail(f"swarm view needs foxglove-sdk: {INSTALL_HINT}")
    if not 0 <= view_port <= 65535:
        fail(f"--view-port: {view_port} is not in 0..65535")
    sc = load_scenario(scenario, {"run.id": run, "run.agents": agents}, mode="client",
                       connect=connect)
    try:
        check_run_id(sc.run.id)
    except ValueError as exc:
        fail(f"--run: {exc}")
    viewer = Viewer(sc.zenoh, sc.run.id, sc.run.agents, host=view_host, port=view_port)
    try:
        reason = viewer.serve(stop_on_signals())
    except ViewerError as exc:
        fail(f"--view-port: {exc}", code=1)
    except (TransportError, ConfigError) as exc:
        fail(f"view: {exc} (check --connect and --scenario)", code=1)
    typer.echo(f"view: {reason}; forwarded {viewer.forwarded} records "
               f"({viewer.forwarded_bytes // 1000} kB)", err=True)


def register(app: typer.Typer) -> None:
    app.command("view")(view_command)
