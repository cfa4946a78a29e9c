"""The GUI's web server (aiohttp): the static page, and one WebSocket per browser.

Start it with :func:`start_in_thread` (it serves from its own thread and event loop):

- beside a lockstep simulation: ``start_in_thread(config, runner=lockstep_runner)`` adds the
  bridge node to the runner; drive the runner with :class:`botlab.runtime.pacing.PacedRunner`
  so that simulated time keeps pace with the wall clock while someone watches;
- on a live bus: ``start_in_thread(config, url=UDPM)`` runs the bridge in a real-time runner;
- on a log: ``start_in_thread(config, log=path)`` replays it (play, pause, speed, jump).

It serves on ``config.gui.host`` (127.0.0.1 by default). On any other address it requires a
token (printed by ``botlab gui``, part of :attr:`GuiHandle.url`, with the machine's own address
when it serves on all of them). Every request and WebSocket upgrade has its ``Host`` and
``Origin`` checked (:func:`host_allowed`): on loopback only loopback names, so that a web page
whose name is re-bound to 127.0.0.1 (DNS rebinding) cannot reach the robot; pages carry a CSP
with ``frame-ancestors 'none'`` and ``X-Frame-Options: DENY``. Every message from a page is
validated (:mod:`botlab.gui.protocol`); a refused one is answered, logged and otherwise ignored.
Each browser gets frames at the update rate from its own sender task, newest state only, so a
slow or vanished browser delays no one else and never the bus.
"""

from __future__ import annotations

import asyncio
import concurrent.futures
import contextlib
import hmac
import ipaddress
import json
import logging
import secrets
import socket
import threading
from collections import deque
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any
from urllib.parse import urlsplit

import numpy as np
from aiohttp import WSMsgType, web

from botlab import __version__
from botlab.config import Config
from botlab.errors import BotlabError
from botlab.gui import commands
from botlab.gui.bridge import GuiBridge
from botlab.gui.hub import EXPLORATION_STATES, TRACE_CHANNELS, ClientView, Hub
from botlab.gui.protocol import ClientMessage, ProtocolError, parse_client_message
from botlab.gui.replay import LogIndex, ReplayPlayer
from botlab.messages import channels, path_message, pose_msg
from botlab.planning.astar import Planner, warm_up
from botlab.runtime.lockstep import LockstepRunner
from botlab.runtime.realtime import RealtimeRunner
from botlab.maps.files import save_grid

log = logging.getLogger("botlab.gui")
STATIC = Path(__file__).with_name("static")
COOKIE = "botlab_gui_token"
SEND_TIMEOUT_S = 5.0      # a browser that takes longer to take one frame is dropped
REFUSALS_LOGGED = 5       # per browser; further refusals are counted and logged every 100th
# The pose a click is planned from, in order of preference (SLAM's map frame first).
PLAN_POSE_ORDER = (channels.SLAM_POSE, channels.ODOMETRY, channels.TRUE_POSE)


SECURITY_HEADERS = {
    "Content-Security-Policy": ("default-src 'self'; img-src 'self' data:; connect-src 'self'; "
                                "object-src 'none'; base-uri 'none'; form-action 'none'; "
                                "frame-ancestors 'none'"),
    "X-Frame-Options": "DENY",
    "X-Content-Type-Options": "nosniff",
    "Referrer-Policy": "no-referrer",   # the token may be in the URL
}


def is_loopback(host: str) -> bool:
    if host == "localhost":
        return True
    try:
        return ipaddress.ip_address(host.strip("[]")).is_loopback
    except ValueError:
        return False


def _is_ip(host: str) -> bool:
    try:
        ipaddress.ip_address(host.strip("[]"))
    except ValueError:
        return False
    return True


def local_names() -> set[str]:
    """This machine's own names (host name, its FQDN and ``.local`` name), lower case."""
    name = socket.gethostname().lower()
    names = {name, name + ".local"}
    with contextlib.suppress(OSError):
        names.add(socket.getfqdn().lower())
    return names


def host_allowed(host_header: str, serve_host: str, names: set[str]) -> bool:
    """Whether a request's ``Host`` (``name[:port]``) names this server. On loopback only
    loopback names (``localhost``, 127.x, ::1); served elsewhere also any IP literal (an
    address cannot be re-bound by a DNS answer), the served name and ``names``."""
    try:
        host = urlsplit("//" + host_header).hostname if host_header else None
    except ValueError:  # a malformed name ("[::1")
        return False
    if not host:
        return False
    if is_loopback(host):
        return True
    if is_loopback(serve_host):
        return False
    return _is_ip(host) or host == serve_host.lower() or host in names


def public_address(host: str) -> str:
    """The address another machine reaches this one at when serving on ``host``: ``host``
    itself unless it is the any-address, then the address of the default route's interface
    (no packet is sent), else the host name's."""
    if host not in ("0.0.0.0", "::", ""):
        return host
    family = socket.AF_INET6 if host == "::" else socket.AF_INET
    probe = "2001:db8::1" if family == socket.AF_INET6 else "192.0.2.1"
    with contextlib.suppress(OSError), socket.socket(family, socket.SOCK_DGRAM) as s:
        s.connect((probe, 9))
        return s.getsockname()[0]
    with contextlib.suppress(OSError):
        return socket.gethostbyname(socket.gethostname())
    return socket.gethostname()


@dataclass(eq=False)
class Client:
    """One connected browser (hashed by identity)."""

    ws: web.WebSocketResponse
    peer: str
    view: ClientView = field(default_factory=ClientView)
    wake: asyncio.Event = field(default_factory=asyncio.Event)
    replies: deque = field(default_factory=lambda: deque(maxlen=32))
    frames: int = 0
    refused: int = 0
    planning: bool = False

    def reply(self, msg_id: int | None, ok: bool, message: str = "", **data: Any) -> None:
        self.replies.append(json.dumps({"type": "reply", "id": msg_id, "ok": ok,
                                        "message": message, **data}))
        self.wake.set()


class GuiServer:
    """The server; every method runs in its event loop (see :func:`start_in_thread`)."""

    def __init__(self, config: Config, hub: Hub, mode: str, bridge: GuiBridge | None = None,
                 replay: ReplayPlayer | None = None, host: str | None = None,
                 port: int | None = None, token: str | None = None,
                 save_dir: str | Path | None = None) -> None:
        self.config = config
        self.hub = hub
        self.mode = mode
        self.bridge = bridge
        self.replay = replay
        self.host = config.gui.host if host is None else host
        self.port = config.gui.port if port is None else port
        if token is None and not is_loopback(self.host):
            token = secrets.token_urlsafe(18)
        self.token = token
        self._names = local_names()
        self.save_dir = Path(config.gui.save_dir if save_dir is None else save_dir)
        self.clients: set[Client] = set()
        self.refused_total = 0
        self._planner = Planner.from_config(config)
        self._plan_pool = concurrent.futures.ThreadPoolExecutor(1, thread_name_prefix="gui-plan")
        self._runner: web.AppRunner | None = None
        self._ticker: asyncio.Task | None = None

    # ----- life cycle ----------------------------------------------------------------------

    @property
    def url(self) -> str:
        """The URL to open: on the any-address, with this machine's own address."""
        host = public_address(self.host)
        host = f"[{host}]" if ":" in host else host
        return f"http://{host}:{self.port}/" + (f"?token={self.token}" if self.token else "")

    async def start(self) -> None:
        app = web.Application(middlewares=[self._guard, self._auth])
        app.router.add_get("/", self._index)
        app.router.add_get("/ws", self._websocket)
        app.router.add_static("/static/", STATIC, show_index=False, follow_symlinks=False)
        self._runner = web.AppRunner(app, access_log=None, handle_signals=False)
        await self._runner.setup()
        site = web.TCPSite(self._runner, self.host, self.port)
        try:
            await site.start()
        except OSError as exc:
            await self._runner.cleanup()
            raise BotlabError(f"gui: cannot serve on {self.host}:{self.port}: {exc.strerror or exc}") from None
        self.port = self._runner.addresses[0][1]  # the real port when 0 was asked
        self._plan_pool.submit(warm_up)  # compile A* now, not on the first click
        self._ticker = asyncio.create_task(self._tick_loop())

    async def stop(self) -> None:
        if self._ticker:
            self._ticker.cancel()
        for c in list(self.clients):
            with contextlib.suppress(Exception):
                await c.ws.close(code=1001, message=b"server stopping")
        if self._runner:
            await self._runner.cleanup()
        self._plan_pool.shutdown(wait=False, cancel_futures=True)

    async def _tick_loop(self) -> None:
        loop = asyncio.get_running_loop()
        period = 1.0 / self.config.gui.update_hz
        last = due = loop.time()
        while True:
            now = loop.time()
            if self.replay is not None:
                self.replay.advance(now - last)
            last = now
            try:
                self.hub.update()
            except Exception:  # a bug in one layer must not stop the GUI
                log.exception("gui: update failed")
            for c in self.clients:
                c.wake.set()
            # Keep the average rate through short stalls (a busy CPU), catching up with what
            # arrived meanwhile; after a long one (half a second) skip the missed ticks.
            due += period
            if due < now - 5 * period:
                due = now
            await asyncio.sleep(max(0.0, due - loop.time()))

    # ----- HTTP ----------------------------------------------------------------------------

    @web.middleware
    async def _guard(self, request: web.Request, handler):
        """Host and Origin on every request; the security headers on every answer."""
        origin = request.headers.get("Origin")
        why = None
        if not host_allowed(request.headers.get("Host", ""), self.host, self._names):
            why = f"host {request.headers.get('Host', '')[:80]!r} is not this server's"
        elif origin is not None and not self._origin_ok(request):
            why = f"cross-origin request from {origin[:80]!r}"
        if why is not None:
            log.warning("gui: refused %s %s from %s: %s", request.method, request.path, request.remote, why)
            raise web.HTTPForbidden(text=f"botlab gui: {why}\n", headers=SECURITY_HEADERS)
        try:
            resp = await handler(request)
        except web.HTTPException as exc:
            exc.headers.update(SECURITY_HEADERS)
            raise
        if not resp.prepared:  # a WebSocket has sent its headers already
            resp.headers.update(SECURITY_HEADERS)
        return resp

    @web.middleware
    async def _auth(self, request: web.Request, handler):
        if self.token:
            given = request.query.get("token") or request.cookies.get(COOKIE, "")
            if not hmac.compare_digest(given.encode(), self.token.encode()):
                log.warning("gui: refused %s %s from %s: missing or wrong token",
                            request.method, request.path, request.remote)
                raise web.HTTPForbidden(text="botlab gui: this address needs the token printed at start\n")
        return await handler(request)

    async def _index(self, request: web.Request) -> web.StreamResponse:
        resp = web.FileResponse(STATIC / "index.html", headers={"Cache-Control": "no-cache"})
        if self.token:
            resp.set_cookie(COOKIE, self.token, httponly=True, samesite="Strict")
        return resp

    def _origin_ok(self, request: web.Request) -> bool:
        """A page from another site must not drive the robot through a visitor's browser: the
        Origin, when sent, is this very server (same scheme-less host and port as Host)."""
        origin = request.headers.get("Origin")
        if origin is None:
            return True
        try:
            parts = urlsplit(origin)
        except ValueError:
            return False
        return parts.scheme in ("http", "https") and parts.netloc.lower() == request.host.lower()

    async def _websocket(self, request: web.Request) -> web.StreamResponse:
        if len(self.clients) >= self.config.gui.max_clients:
            log.warning("gui: refused a browser from %s: %d connected (gui.max_clients)",
                        request.remote, len(self.clients))
            raise web.HTTPServiceUnavailable(text="botlab gui: too many browsers connected\n")
        limit = self.config.gui.max_message_bytes
        # aiohttp closes the connection on messages beyond 4x the limit; up to that, a message
        # over the limit is refused with a reply and the connection stays.
        ws = web.WebSocketResponse(heartbeat=10.0, max_msg_size=4 * limit + 1024, compress=False)
        await ws.prepare(request)
        client = Client(ws, str(request.remote))
        self.clients.add(client)
        log.info("gui: browser %s connected (%d now)", client.peer, len(self.clients))
        sender = asyncio.create_task(self._sender(client))
        try:
            await ws.send_str(json.dumps(self._hello()))
            async for msg in ws:
                if msg.type == WSMsgType.TEXT:
                    await self._on_text(client, msg.data)
                elif msg.type == WSMsgType.BINARY:
                    self._refuse(client, None, "binary messages are not accepted")
                elif msg.type == WSMsgType.ERROR:
                    self._refuse(client, None, f"connection error: {ws.exception()}")
        finally:
            self.clients.discard(client)
            sender.cancel()
            log.info("gui: browser %s left (%d now)", client.peer, len(self.clients))
        return ws

    def _hello(self) -> dict[str, Any]:
        r = self.config.robot
        return {
            "type": "hello", "version": __version__, "mode": self.mode,
            "update_hz": self.config.gui.update_hz, "trace_channels": list(TRACE_CHANNELS),
            "exploration_states": list(EXPLORATION_STATES),
            "robot": {"radius": r.radius, "wheel_base": r.wheel_base,
                      "max_forward_speed": r.max_forward_speed, "max_turn_speed": r.max_turn_speed},
            "save_dir": str(self.save_dir), "map_suffixes": list(commands.MAP_SUFFIXES),
            "can_drive": self.bridge is not None,
            "replay": self.replay.state() if self.replay else None,
        }

    async def _sender(self, client: Client) -> None:
        """Sends this browser its replies and, at each tick, the newest frame."""
        ws = client.ws
        try:
            while not ws.closed:
                await client.wake.wait()
                client.wake.clear()
                while client.replies:
                    await asyncio.wait_for(ws.send_str(client.replies.popleft()), SEND_TIMEOUT_S)
                frame = self.hub.frame(client.view)
                if frame is not None:
                    await asyncio.wait_for(ws.send_bytes(frame), SEND_TIMEOUT_S)
                    client.frames += 1
        except asyncio.CancelledError:
            raise
        except Exception as exc:  # a closed or stuck connection: this browser only
            log.info("gui: dropping browser %s (%s)", client.peer, type(exc).__name__)
            with contextlib.suppress(Exception):
                await ws.close()

    # ----- requests from the page ----------------------------------------------------------

    def _refuse(self, client: Client, msg_id: int | None, why: str) -> None:
        client.refused += 1
        self.refused_total += 1
        if client.refused <= REFUSALS_LOGGED or client.refused % 100 == 0:
            log.warning("gui: refused a message from %s (%d so far): %s", client.peer, client.refused, why)
        client.reply(msg_id, False, why)

    async def _on_text(self, client: Client, text: str) -> None:
        try:
            msg = parse_client_message(text, self.config.gui.max_message_bytes)
        except ProtocolError as exc:
            self._refuse(client, None, str(exc))
            return
        try:
            await self._dispatch(client, msg)
        except BotlabError as exc:
            self._refuse(client, msg.id, str(exc))
        except Exception:  # a bug must cost one request, not the server
            log.exception("gui: request %s failed", msg.type)
            client.reply(msg.id, False, f"internal error handling {msg.type} (see the server log)")

    def _publish(self, channel: str, message: Any) -> None:
        if self.bridge is None:
            raise BotlabError("this GUI replays a log: it sends nothing")
        if not self.bridge.send(channel, message):
            raise BotlabError("the bus is not keeping up; try again")

    async def _dispatch(self, client: Client, msg: ClientMessage) -> None:
        kind = msg.type
        if kind == "drive":
            v, w = commands.teleop_command(msg["forward"], msg["turn"], msg["speed"], msg["trim"],
                                           self.config.robot)
            self._publish(channels.MBOT_MOTOR_COMMAND, commands.motor_command(v, w))
            client.reply(msg.id, True, trans_v=v, angular_v=w)
        elif kind == "layers":
            client.view.show("distance", msg["distance"])
            client.reply(msg.id, True)
        elif kind == "stop":
            # An empty path makes the motion controller drop its path; then stop the wheels.
            self._publish(channels.CONTROLLER_PATH, path_message(np.zeros((0, 3))))
            self._publish(channels.MBOT_MOTOR_COMMAND, commands.motor_command(0.0, 0.0))
            client.reply(msg.id, True, "stopped")
        elif kind == "goal":
            await self._plan(client, msg)
        elif kind == "odometry_goal":
            odom = self.hub.pose(channels.ODOMETRY)
            if odom is None:
                raise BotlabError("no ODOMETRY yet: cannot send an odometry-frame path")
            path = commands.odometry_goal_path((msg["x"], msg["y"]), odom, self.hub.pose(channels.SLAM_POSE))
            self._publish(channels.CONTROLLER_PATH, path)
            client.reply(msg.id, True, "odometry-frame path sent",
                         path=[[p.x, p.y, p.theta] for p in path.path])
        elif kind == "exploration":
            self._publish(channels.EXPLORATION_COMMAND, commands.exploration_command(msg["command"]))
            if msg["command"] == "reset":
                self.hub.clear_exploration()
            client.reply(msg.id, True, f"exploration {msg['command']} sent")
        elif kind == "save_map":
            grid = self.hub.grid
            if grid is None:
                raise BotlabError("no SLAM_MAP received yet: nothing to save")
            path = commands.map_save_path(self.save_dir, msg["name"])
            path.parent.mkdir(parents=True, exist_ok=True)
            try:
                written = save_grid(grid.copy(), path)
            except OSError as exc:
                raise BotlabError(f"cannot save the map to {path}: {exc.strerror or exc}") from None
            log.info("gui: saved the map to %s", ", ".join(map(str, written)))
            client.reply(msg.id, True, f"saved {', '.join(p.name for p in written)}",
                         files=[str(p) for p in written])
        elif kind == "replay":
            self._replay_control(client, msg)

    async def _plan(self, client: Client, msg: ClientMessage) -> None:
        """A* from the robot's pose (or, inside the clearance, from the nearest cell out of it)
        to the click on the latest map; without a map, the goal goes out on BOTGUI_GOAL for
        whichever planner listens."""
        goal = (msg["x"], msg["y"], 0.0)
        grid = self.hub.grid
        if grid is None:
            self._publish(channels.BOTGUI_GOAL, pose_msg(0, *goal))
            client.reply(msg.id, True, "no map yet: goal sent on BOTGUI_GOAL")
            return
        source = next((ch for ch in PLAN_POSE_ORDER if self.hub.pose(ch) is not None), None)
        if source is None:
            raise BotlabError("no robot pose yet (SLAM_POSE, ODOMETRY or TRUE_POSE)")
        if client.planning:
            raise BotlabError("still planning the previous click")
        start = self.hub.pose(source)
        version = self.hub.slots["map"].version
        client.planning = True
        try:
            plan = await asyncio.get_running_loop().run_in_executor(
                self._plan_pool, self._plan_blocking, grid, version, start, goal)
        finally:
            client.planning = False
        if not plan.found:
            raise BotlabError(f"no path: {plan.reason}")
        self._publish(channels.CONTROLLER_PATH, path_message(plan.poses, plan.utime))
        client.reply(msg.id, True, f"path of {len(plan.poses)} poses from {source}",
                     path=plan.poses.tolist(), source=source)

    def _plan_blocking(self, grid, version, start, goal):
        """A* on ``grid``; a robot inside its clearance (pushed, or parked by a wall) first
        backs out to the nearest passable cell (``exploration.start_escape_radius``)."""
        self._planner.set_map(grid, version)
        return self._planner.plan_escaping(start, goal, self.config.exploration.start_escape_radius)

    def _replay_control(self, client: Client, msg: ClientMessage) -> None:
        if self.replay is None:
            raise BotlabError("not replaying a log")
        action = msg["action"]
        if action == "play":
            self.replay.play()
        elif action == "pause":
            self.replay.pause()
        elif action == "seek":
            if msg.get("t") is None:
                raise BotlabError("replay seek needs t (seconds from the log's start)")
            self.replay.seek(msg["t"])
            self.hub.update()
        elif action == "speed":
            if msg.get("speed") is None:
                raise BotlabError("replay speed needs speed")
            self.replay.set_speed(msg["speed"])
        for c in self.clients:
            c.wake.set()
        client.reply(msg.id, True, action, replay=self.replay.state())


class GuiHandle:
    """A GUI server running in its own thread. :meth:`stop` ends it (and the bridge's runner
    in live mode)."""

    def __init__(self, server: GuiServer, loop: asyncio.AbstractEventLoop, thread: threading.Thread,
                 live: tuple[RealtimeRunner, threading.Thread] | None = None) -> None:
        self.server, self._loop, self._thread, self._live = server, loop, thread, live

    @property
    def url(self) -> str:
        return self.server.url

    @property
    def token(self) -> str | None:
        return self.server.token

    @property
    def hub(self) -> Hub:
        return self.server.hub

    @property
    def bridge(self) -> GuiBridge | None:
        return self.server.bridge

    def client_count(self) -> int:
        return len(self.server.clients)

    def stop(self) -> None:
        if self._live is not None:
            self._live[0].request_stop()
            self._live[1].join(5)
        if self._loop.is_running():
            fut = asyncio.run_coroutine_threadsafe(self.server.stop(), self._loop)
            with contextlib.suppress(Exception):
                fut.result(10)
            self._loop.call_soon_threadsafe(self._loop.stop)
        self._thread.join(10)

    def __enter__(self) -> "GuiHandle":
        return self

    def __exit__(self, *_exc) -> None:
        self.stop()


def start_in_thread(config: Config, *, runner: LockstepRunner | None = None, url: str | None = None,
                    log_path: str | Path | None = None, remap: dict[str, str] | None = None,
                    host: str | None = None, port: int | None = None, token: str | None = None,
                    save_dir: str | Path | None = None) -> GuiHandle:
    """Serve the GUI from a background thread; exactly one of ``runner`` (a lockstep
    simulation: the bridge node is added to it; pace it with
    :class:`botlab.runtime.pacing.PacedRunner`), ``url`` (a live LCM bus) or ``log_path`` (a
    log to replay, ``remap`` renaming its channels)."""
    if sum(x is not None for x in (runner, url, log_path)) != 1:
        raise ValueError("give exactly one of runner, url or log_path")
    hub = Hub(config)
    bridge = replay = live = None
    if log_path is not None:
        replay, mode = ReplayPlayer(LogIndex(log_path, remap), hub), "replay"
    else:
        bridge = GuiBridge(hub)
        if runner is not None:
            runner.add(bridge)
            mode = "sim"
        else:
            assert url is not None  # exactly one of the three was given
            rt = RealtimeRunner([bridge], url=url)
            t = threading.Thread(target=rt.run, kwargs={"install_signals": False},
                                 name="gui-lcm", daemon=True)
            live, mode = (rt, t), "live"
    server = GuiServer(config, hub, mode, bridge, replay, host, port, token, save_dir)
    loop = asyncio.new_event_loop()
    started = threading.Event()
    failure: list[BaseException] = []

    def serve() -> None:
        asyncio.set_event_loop(loop)
        try:
            loop.run_until_complete(server.start())
        except BaseException as exc:  # reported to the caller below
            failure.append(exc)
            started.set()
            loop.close()
            return
        started.set()
        loop.run_forever()
        loop.run_until_complete(loop.shutdown_asyncgens())
        loop.close()

    thread = threading.Thread(target=serve, name="gui-server", daemon=True)
    thread.start()
    started.wait(30)
    if failure:
        raise failure[0]
    if live is not None:
        live[1].start()
    return GuiHandle(server, loop, thread, live)
