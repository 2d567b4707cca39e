"""The dashboard's HTTP server (stdlib), bound to 127.0.0.1 only.

    GET  /?token=T    the page (static/index.html)
    GET  /static/P    the page's other files under static/ (view3d.js, the vendored
                      three.js and its licence), read once at start; no other path
    GET  /state       JSON snapshot: telemetry, map cells, trail (the page polls it)
    GET  /geometry    leg mounts and link lengths, for drawing the legs
    POST /command     body {"button": "forward" | "back" | "left" | "right" | "stop" | "estop"}
                      or {"goal_mm": [x, y]}: go there (world frame, host/navigator.py)

Every request, GETs included, must carry:
- a Host of 127.0.0.1:PORT or localhost:PORT. A web page that rebinds its own name to
  127.0.0.1 (DNS rebinding) reaches this port as a same-origin site, but its requests
  still name its own host;
- the session's token, a random secret made when the server starts and printed in the
  address (`http://127.0.0.1:PORT/?token=T`): in the `X-Mrowa-Token` header (the page
  sends it so) or a `token` query parameter. No other page can know it, so no other page
  can read the state or press a button, whatever its origin or the browser's rules;
- no Origin other than this server's own, if the request has one (a browser names the
  page a cross-origin request comes from; a same-origin GET may have none).
Any of those wrong is a 403 that says which, and nothing is done.

The body of /command is read within READ_TIMEOUT_S (a body shorter than its
Content-Length is a 400 once it has passed, not a thread held forever), parsed as JSON
and checked against the button names; nothing else from the request is used. A client
that hangs up early is no error of the server's: it is dropped without a word.
"""

from __future__ import annotations

import json
import math
import secrets
import sys
import threading
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from importlib import resources
from urllib.parse import parse_qs, urlsplit

from mrowa.host.dashboard.feed import BUTTONS

MAX_BODY = 1024
MAX_GOAL_MM = 1e7            # a goal within the terrain's bound on positions (10 km)
READ_TIMEOUT_S = 5.0         # for the request line, the headers and the body each
TOKEN_HEADER = "X-Mrowa-Token"
HOSTS = ("127.0.0.1", "localhost")


TYPES = {".js": "text/javascript; charset=utf-8", ".html": "text/html; charset=utf-8",
         ".css": "text/css; charset=utf-8"}           # anything else is served as plain text


def _page() -> bytes:
    return resources.files("mrowa.host.dashboard").joinpath("static/index.html").read_bytes()


def _static_files() -> dict[str, tuple[bytes, str]]:
    """Every file under static/, by its URL path (/static/a/b.js): its bytes and type.
    A fixed table, so no request path ever reaches the file system."""
    out: dict[str, tuple[bytes, str]] = {}

    def walk(node, prefix: str) -> None:
        for child in node.iterdir():
            if child.is_dir():
                walk(child, f"{prefix}{child.name}/")
            elif child.is_file():
                ext = child.name[child.name.rfind("."):] if "." in child.name else ""
                out[f"{prefix}{child.name}"] = (child.read_bytes(),
                                                TYPES.get(ext, "text/plain; charset=utf-8"))
    walk(resources.files("mrowa.host.dashboard").joinpath("static"), "/static/")
    return out


class DashboardServer(ThreadingHTTPServer):
    """The server and its session: `token` and `url`, the address to print."""

    token: str

    @property
    def port(self) -> int:
        return self.server_address[1]

    @property
    def url(self) -> str:
        return f"http://127.0.0.1:{self.port}/?token={self.token}"

    def handle_error(self, request, client_address) -> None:
        # a client that hung up or stalled: nothing to report; anything else is a bug
        if isinstance(sys.exc_info()[1], (ConnectionError, TimeoutError)):
            return
        super().handle_error(request, client_address)


def make_server(feed, port: int = 0, geometry=None, token: str | None = None,
                read_timeout_s: float = READ_TIMEOUT_S) -> DashboardServer:
    page = _page()
    static = _static_files()
    geo = json.dumps(_geometry_json(geometry)).encode()
    token = token or secrets.token_urlsafe(24)
    holder: dict = {}                   # the bound port, known once the server exists

    def allowed_hosts() -> set[str]:
        p = holder["port"]
        return {f"{h}:{p}" for h in HOSTS} | (set(HOSTS) if p == 80 else set())

    class Handler(BaseHTTPRequestHandler):
        timeout = read_timeout_s        # socket timeout: every read and write is bounded

        def log_message(self, *args):     # quiet: the terminal shows the run's progress
            pass

        def _send(self, code: int, body: bytes, ctype: str = "text/plain; charset=utf-8") -> None:
            self.send_response(code)
            self.send_header("Content-Type", ctype)
            self.send_header("Content-Length", str(len(body)))
            self.send_header("Cache-Control", "no-store")
            # the page's address holds the token: never pass it on, never be framed
            self.send_header("Referrer-Policy", "no-referrer")
            self.send_header("X-Frame-Options", "DENY")
            self.send_header("Content-Security-Policy", "frame-ancestors 'none'")
            self.send_header("X-Content-Type-Options", "nosniff")
            self.end_headers()
            self.wfile.write(body)

        def _refusal(self, query: dict) -> str | None:
            """Why this request is refused (one line), or None."""
            hosts = self.headers.get_all("Host") or []
            if len(hosts) != 1 or hosts[0].strip().lower() not in allowed_hosts():
                return f"Host: must be 127.0.0.1:{holder['port']} or localhost:{holder['port']}"
            origin = self.headers.get("Origin")
            if origin is not None and origin.strip().lower() not in {f"http://{h}" for h in allowed_hosts()}:
                return "Origin: requests from other pages are not taken"
            got = self.headers.get(TOKEN_HEADER) or next(iter(query.get("token", [])), "")
            if not secrets.compare_digest(got.encode(), token.encode()):
                return ("token: missing or wrong; open the address mrowa printed "
                        "(http://127.0.0.1:PORT/?token=...)")
            return None

        def _route(self) -> str | None:
            """The request's path if it may be served; else a 403 has been sent."""
            url = urlsplit(self.path)
            why = self._refusal(parse_qs(url.query))
            if why is not None:
                self.close_connection = True
                self._send(403, why.encode() + b"\n")
                return None
            return url.path

        def do_GET(self):
            path = self._route()
            if path is None:
                return
            if path in ("/", "/index.html"):
                self._send(200, page, "text/html; charset=utf-8")
            elif path == "/state":
                self._send(200, json.dumps(feed.snapshot()).encode(), "application/json")
            elif path == "/geometry":
                self._send(200, geo, "application/json")
            elif path in static:
                self._send(200, *static[path])
            else:
                self._send(404, b"not found\n")

        def do_POST(self):
            path = self._route()
            if path is None:
                return
            self.close_connection = True      # whatever happens, one request a connection
            if path != "/command":
                self._send(404, b"not found\n")
                return
            body = self._body()
            if body is None:
                return
            try:
                body = json.loads(body)
            except (ValueError, RecursionError):      # not JSON, not UTF-8, nested too deep
                self._send(400, b'body: not JSON; expected {"button": NAME}\n')
                return
            goal = _goal(body)
            button = body.get("button") if isinstance(body, dict) and len(body) == 1 else None
            if goal is None and not (isinstance(button, str) and button in BUTTONS):
                self._send(400, f'body: expected {{"button": NAME}}, NAME one of '
                                f'{", ".join(BUTTONS)}; or {{"goal_mm": [X, Y]}}, '
                                f'|X|, |Y| <= {MAX_GOAL_MM:g}\n'.encode())
                return
            if goal is not None:
                feed.goal(*goal)
            else:
                feed.command(button)
            self._send(200, b'{"ok": true}', "application/json")

        def _body(self) -> bytes | None:
            """The whole body, or None when a 400 has been sent instead."""
            if self.headers.get("Transfer-Encoding") is not None:
                self._send(400, b"body: Transfer-Encoding not taken; send a Content-Length\n")
                return None
            try:
                n = int(self.headers.get("Content-Length", "0"))
            except ValueError:
                n = -1
            if not 0 < n <= MAX_BODY:
                self._send(400, f"Content-Length: expected 1..{MAX_BODY}\n".encode())
                return None
            try:
                data = self.rfile.read(n)
            except TimeoutError:
                data = None
            if data is None or len(data) < n:     # stalled, or the client shut its side
                self._send(400, f"body: shorter than its Content-Length {n} "
                                f"(waited {read_timeout_s:g} s)\n".encode())
                return None
            return data

    server = DashboardServer(("127.0.0.1", port), Handler)
    server.token = token
    holder["port"] = server.port
    return server


def _goal(body) -> tuple[float, float] | None:
    """(x, y) from {"goal_mm": [x, y]}, two finite numbers within MAX_GOAL_MM; else None."""
    if not (isinstance(body, dict) and list(body) == ["goal_mm"]):
        return None
    g = body["goal_mm"]
    if not (isinstance(g, list) and len(g) == 2
            and all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in g)):
        return None
    try:
        x, y = float(g[0]), float(g[1])
    except OverflowError:                      # an integer of hundreds of digits
        return None
    if not all(math.isfinite(v) and abs(v) <= MAX_GOAL_MM for v in (x, y)):
        return None
    return x, y


def _geometry_json(geometry) -> dict:
    """Leg mounts and link lengths for drawing the legs from the measured angles."""
    if geometry is None:
        from mrowa.geometry import default
        geometry = default()
    return {"legs": [{"leg": g.leg, "l1": g.l1_mm, "l2": g.l2_mm, "rot_z_pi": g.rot_z_pi,
                      "d1": g.d1_mm, "d2": g.d2_mm, "d3": g.d3_mm} for g in geometry.legs]}


SHUTDOWN_POLL_S = 0.05       # shutdown() waits up to this for the serving loop to see it


def serve_in_thread(server: ThreadingHTTPServer) -> threading.Thread:
    th = threading.Thread(target=server.serve_forever, kwargs={"poll_interval": SHUTDOWN_POLL_S},
                          name="dashboard", daemon=True)
    th.start()
    return th
