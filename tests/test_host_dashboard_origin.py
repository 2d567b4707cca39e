"""The dashboard's server (host/dashboard/server.py) against requests no page of its own
sends, made directly with http.client and raw sockets: other pages' commands (CSRF), a
rebound name (DNS rebinding), no or a wrong token, malformed and short bodies, clients
that hang up. Each refused request leaves the robot's commands untouched.

The server runs in this process, so its stderr is this test's (capfd) and a hang-up's
handler can be waited for (the server's shutdown_request, called when a handler is done)."""

import http.client
import json
import socket
import struct
import threading

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from mrowa.host.dashboard.feed import BUTTONS, LiveHost
from mrowa.host.dashboard.server import _goal   # a goal is the one other command
from mrowa.host.dashboard.server import MAX_BODY, TOKEN_HEADER, make_server, serve_in_thread
from mrowa.host.mapper import HeightMap

TOKEN = "session-token-for-the-test"
READ_TIMEOUT_S = 1.0        # the server's; the test waits for its answer, asserts no time
GUARD_S = 60.0              # the test's own socket timeout: a hang fails, never blocks


class Dashboard:
    def __init__(self, feed=None):
        self.feed = feed or LiveHost(HeightMap(20.0, 9.0, (0.0, 0.0, 0.0)))
        self.server = make_server(self.feed, 0, token=TOKEN, read_timeout_s=READ_TIMEOUT_S)
        self.port = self.server.port
        self.done = []                              # (handler finished, it raised) events
        self.errors = []
        orig_shutdown, orig_error = self.server.shutdown_request, self.server.handle_error

        def shutdown_request(request):
            orig_shutdown(request)
            with self.lock:
                for ev in self.done:
                    ev.set()

        def handle_error(request, address):
            self.errors.append(address)
            orig_error(request, address)
        self.lock = threading.Lock()
        self.server.shutdown_request = shutdown_request
        self.server.handle_error = handle_error
        serve_in_thread(self.server)

    def close(self):
        self.server.shutdown()
        self.server.server_close()

    def request(self, method, path, body=None, headers=None, token=TOKEN):
        h = {"Host": f"127.0.0.1:{self.port}"}
        if token is not None:
            h[TOKEN_HEADER] = token
        h.update(headers or {})
        h = {k: v for k, v in h.items() if v is not None}
        c = http.client.HTTPConnection("127.0.0.1", self.port, timeout=GUARD_S)
        try:
            c.request(method, path, body=body, headers=h)
            r = c.getresponse()
            return r.status, r.read()
        finally:
            c.close()

    def command(self, body, **kw):
        if not isinstance(body, bytes):
            body = json.dumps(body).encode()
        return self.request("POST", "/command", body,
                            {"Content-Type": "application/json", **kw.pop("headers", {})}, **kw)

    def reset(self) -> None:
        f = self.feed
        with f.lock:
            f.sent.clear()
            f.driving = False
            f.client.take()

    def untouched(self) -> bool:
        """No command taken: none recorded, none queued for the robot, not driving."""
        f = self.feed
        with f.lock:
            return f.sent == [] and not f.driving and f.client.take() == b""


@pytest.fixture
def dash():
    d = Dashboard()
    yield d
    d.close()


@pytest.fixture(scope="module")
def shared():
    d = Dashboard()
    yield d
    d.close()


def raw(port: int) -> socket.socket:
    return socket.create_connection(("127.0.0.1", port), timeout=GUARD_S)


def read_all(s: socket.socket) -> bytes:
    out = b""
    while chunk := s.recv(65536):
        out += chunk
    return out


def status_of(response: bytes) -> int:
    return int(response.split(b" ", 2)[1])


# -- the page's own requests are served ------------------------------------------------

def test_the_session_token_is_asked_of_every_request_and_taken_from_the_header_or_the_query(dash):
    assert dash.server.url == f"http://127.0.0.1:{dash.port}/?token={TOKEN}"
    assert dash.request("GET", f"/?token={TOKEN}", token=None)[0] == 200
    for path in ("/state", "/geometry"):
        assert dash.request("GET", path)[0] == 200
        assert dash.request("GET", f"{path}?token={TOKEN}", token=None)[0] == 200
    assert dash.request("GET", f"/state?token={TOKEN}", headers={"Host": f"localhost:{dash.port}"},
                        token=None)[0] == 200
    assert dash.untouched()
    # the page's button: same origin (or none, as curl sends), the token in the header
    assert dash.command({"button": "forward"}, headers={"Origin": f"http://127.0.0.1:{dash.port}"}) == \
        (200, b'{"ok": true}')
    assert dash.command({"button": "stop"}, headers={"Origin": f"http://localhost:{dash.port}"})[0] == 200
    assert dash.command({"button": "estop"})[0] == 200
    assert dash.feed.sent == ["forward", "stop", "estop"]


def test_without_a_token_each_server_makes_its_own():
    a, b = (make_server(LiveHost(HeightMap(20.0, 9.0, (0.0, 0.0, 0.0))), 0) for _ in range(2))
    try:
        assert len(a.token) >= 32 and a.token != b.token
        assert a.url.startswith("http://127.0.0.1:") and a.server_address[0] == "127.0.0.1"
    finally:
        a.server_close()
        b.server_close()


# -- other pages (CSRF) ----------------------------------------------------------------

@pytest.mark.parametrize("why, headers, token", [
    ("a foreign page, token leaked", {"Origin": "http://evil.example"}, TOKEN),
    ("a foreign page on this host's other port", {"Origin": "http://127.0.0.1:1"}, TOKEN),
    ("a sandboxed or file: page", {"Origin": "null"}, TOKEN),
    ("an https page of the same name", {"Origin": "https://127.0.0.1:{port}"}, TOKEN),
    ("no token (a form post from any page)", {"Content-Type": "text/plain"}, None),
    ("no token, a foreign origin", {"Origin": "http://evil.example"}, None),
    ("a wrong token", {}, "guessed"),
    ("an empty token", {}, ""),
    ("the token with a tail", {}, TOKEN + "x"),
])
def test_a_command_from_another_page_is_refused_and_nothing_is_done(dash, why, headers, token):
    headers = {k: v.format(port=dash.port) for k, v in headers.items()}
    status, body = dash.command({"button": "forward"}, headers=headers, token=token)
    assert status == 403, why
    assert body.startswith(b"Origin: " if "Origin" in headers else b"token: "), body
    assert dash.untouched(), why
    assert dash.request("GET", "/state")[0] == 200          # and the server goes on


def test_the_token_in_the_query_does_not_pass_a_foreign_origin(dash):
    status, _ = dash.command({"button": "forward"}, token=None,
                             headers={"Origin": "http://evil.example", "Content-Type": "text/plain"})
    assert status == 403
    c = http.client.HTTPConnection("127.0.0.1", dash.port, timeout=GUARD_S)
    c.request("POST", f"/command?token={TOKEN}", body=b'{"button": "forward"}',
              headers={"Origin": "http://evil.example", "Content-Type": "text/plain"})
    assert c.getresponse().status == 403
    c.close()
    assert dash.untouched()


@pytest.mark.parametrize("path", ["/", "/index.html", "/state", "/geometry", "/nowhere"])
def test_no_get_is_served_without_the_token(dash, path):
    status, body = dash.request("GET", path, token=None)
    assert status == 403 and body.startswith(b"token: ") and b"?token=" in body


# -- a rebound name (DNS rebinding) ----------------------------------------------------

@pytest.mark.parametrize("host", [
    "evil.example:{port}", "evil.example", "127.0.0.1.evil.example:{port}", "127.0.0.1:1",
    "127.0.0.1", "localhost", "[::1]:{port}", "0.0.0.0:{port}", "", "127.0.0.1:{port}@evil.example",
])
def test_a_foreign_host_is_refused_on_state_the_page_and_commands_even_with_the_token(dash, host):
    host = host.format(port=dash.port)
    for method, path in (("GET", "/state"), ("GET", f"/?token={TOKEN}"), ("GET", "/geometry")):
        status, body = dash.request(method, path, headers={"Host": host})
        assert (status, body.split(b":")[0]) == (403, b"Host"), (host, path)
    status, body = dash.command({"button": "forward"}, headers={"Host": host})
    assert (status, body.split(b":")[0]) == (403, b"Host"), host
    assert dash.untouched()


def test_no_host_or_two_hosts_are_refused(dash):
    for head in (b"GET /state HTTP/1.0\r\n",
                 b"GET /state HTTP/1.1\r\nHost: 127.0.0.1:%d\r\nHost: evil.example:%d\r\n" % (dash.port, dash.port)):
        s = raw(dash.port)
        s.sendall(head + f"{TOKEN_HEADER}: {TOKEN}\r\n\r\n".encode())
        got = read_all(s)
        s.close()
        assert status_of(got) == 403 and b"\r\n\r\nHost: " in got, got


# -- bodies ----------------------------------------------------------------------------

@pytest.mark.parametrize("body", [
    {"button": []}, {"button": {}}, {"button": None}, {"button": 1}, {"button": ["forward"]},
    {"button": "FORWARD"}, {"button": "forward", "also": 1}, {}, [], ["forward"], "forward",
    None, 1.5, {"Button": "forward"},
])
def test_a_command_that_is_not_one_button_is_a_400(dash, body):
    status, text = dash.command(body)
    assert status == 400 and text.startswith(b'body: expected {"button": NAME}'), (body, text)
    assert dash.untouched()


@pytest.mark.parametrize("body", [b"{", b"\xff\xfe{}", b"{'button': 'stop'}", b"forward",
                                  b'{"button": NaN', b"[" * 500 + b"]" * 500, b"[" * 1000 + b"]" * 24])
def test_a_body_that_is_not_json_is_a_400(dash, body):
    status, text = dash.command(body)
    assert status == 400 and text.startswith(b"body: "), (body, text)
    assert dash.untouched()


def is_one_button(data: bytes) -> bool:
    try:
        body = json.loads(data)
    except (ValueError, RecursionError):
        return False
    return (isinstance(body, dict) and list(body) == ["button"] and
            isinstance(body["button"], str) and body["button"] in BUTTONS) or _goal(body) is not None


JSON = st.recursive(st.none() | st.booleans() | st.integers() | st.floats() | st.text(max_size=20),
                    lambda kids: st.lists(kids, max_size=4) | st.dictionaries(st.text(max_size=8), kids, max_size=4),
                    max_leaves=12)
NESTED = st.integers(1, MAX_BODY // 2).map(lambda n: "[" * n + "]" * n) | \
    st.integers(1, MAX_BODY).map(lambda n: "{\"button\": " * (n // 12) + "[" * (n % 12))


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(body=JSON | st.dictionaries(st.just("button"), JSON | st.sampled_from(sorted(BUTTONS))))
def test_any_json_but_one_button_is_a_400_and_the_server_goes_on(shared, body):
    data = json.dumps(body).encode()[:MAX_BODY]
    status, _ = shared.command(data)
    assert status == (200 if is_one_button(data) else 400), body
    assert status == 200 or shared.untouched()
    shared.reset()


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(data=st.binary(min_size=1, max_size=MAX_BODY) | NESTED.map(str.encode))
def test_any_bytes_are_a_400_or_a_button(shared, data):
    data = data[:MAX_BODY]
    status, _ = shared.command(data)
    assert status == (200 if is_one_button(data) else 400), data[:80]
    assert status == 200 or shared.untouched()
    shared.reset()


@pytest.mark.parametrize("length", ["0", "-1", "x", str(MAX_BODY + 1), None])
def test_a_missing_or_out_of_range_length_is_a_400(dash, length):
    s = raw(dash.port)
    head = f"POST /command HTTP/1.1\r\nHost: 127.0.0.1:{dash.port}\r\n{TOKEN_HEADER}: {TOKEN}\r\n"
    if length is not None:
        head += f"Content-Length: {length}\r\n"
    s.sendall(head.encode() + b"\r\n")
    got = read_all(s)
    s.close()
    assert status_of(got) == 400 and b"Content-Length: expected 1..1024" in got, got
    assert dash.untouched()


def test_a_chunked_body_is_a_400(dash):
    s = raw(dash.port)
    s.sendall(f"POST /command HTTP/1.1\r\nHost: 127.0.0.1:{dash.port}\r\n{TOKEN_HEADER}: {TOKEN}\r\n"
              "Transfer-Encoding: chunked\r\n\r\n".encode())
    got = read_all(s)
    s.close()
    assert status_of(got) == 400 and b"Transfer-Encoding" in got
    assert dash.untouched()


def short_body(port: int, sent: bytes, length: int) -> socket.socket:
    s = raw(port)
    s.sendall(f"POST /command HTTP/1.1\r\nHost: 127.0.0.1:{port}\r\n{TOKEN_HEADER}: {TOKEN}\r\n"
              f"Content-Type: application/json\r\nContent-Length: {length}\r\n\r\n".encode() + sent)
    return s


def test_a_body_shorter_than_its_length_is_a_400_once_the_read_times_out(dash):
    s = short_body(dash.port, b'{"button": "forward"}', 200)   # and the client waits on
    got = read_all(s)                                          # the server's answer ends it
    s.close()
    assert status_of(got) == 400, got
    assert f"body: shorter than its Content-Length 200 (waited {READ_TIMEOUT_S:g} s)".encode() in got
    assert dash.untouched()


def test_a_body_cut_short_by_the_client_is_a_400_at_once(dash):
    s = short_body(dash.port, b'{"button": "fo', 21)
    s.shutdown(socket.SHUT_WR)                                 # no more is coming
    got = read_all(s)
    s.close()
    assert status_of(got) == 400 and b"shorter than its Content-Length 21" in got
    assert dash.untouched()


def test_a_request_whose_headers_never_end_is_dropped_once_the_read_times_out(dash):
    s = raw(dash.port)
    s.sendall(f"GET /state HTTP/1.1\r\nHost: 127.0.0.1:{dash.port}\r\n".encode())
    assert read_all(s) == b""                                  # closed, the thread freed
    s.close()


# -- hang-ups --------------------------------------------------------------------------

class BigFeed:
    """A feed whose snapshot is larger than the sockets' buffers and is made only once
    the test says so: the server is then writing to a client that has gone."""

    def __init__(self):
        self.asked, self.go = threading.Event(), threading.Event()

    def snapshot(self):
        self.asked.set()
        assert self.go.wait(GUARD_S)
        return {"pad": "x" * 16_000_000}        # more than loopback's buffers hold


def hang_up(s: socket.socket) -> None:
    """Close with a reset (SO_LINGER 0), as a browser tab that is closed may."""
    s.setsockopt(socket.SOL_SOCKET, socket.SO_LINGER, struct.pack("ii", 1, 0))
    s.close()


def head(port: int, path="/state") -> bytes:
    return f"GET {path} HTTP/1.1\r\nHost: 127.0.0.1:{port}\r\n{TOKEN_HEADER}: {TOKEN}\r\n\r\n".encode()


def opened(d: Dashboard, feed: BigFeed, where: str) -> socket.socket:
    """A connection left where the client is about to hang up."""
    if where == "a short body":
        return short_body(d.port, b'{"but', 21)
    if where == "a short body, shut":
        s = short_body(d.port, b'{"but', 21)
        s.shutdown(socket.SHUT_WR)
        return s
    s = raw(d.port)
    if where == "mid request line":
        s.sendall(b"GET /sta")
    elif where == "mid headers":
        s.sendall(head(d.port)[:30])
    elif where == "while the response is written":
        s.sendall(head(d.port))
        assert feed.asked.wait(GUARD_S)
    return s


@pytest.mark.parametrize("where", ["connected", "mid request line", "mid headers", "a short body",
                                   "a short body, shut", "while the response is written"])
def test_a_client_that_hangs_up_leaves_no_traceback(capfd, where):
    feed = BigFeed()
    d = Dashboard(feed)
    try:
        done = threading.Event()
        with d.lock:
            d.done.append(done)
        hang_up(opened(d, feed, where))
        feed.go.set()
        assert done.wait(GUARD_S), "the handler never finished"
        if where == "while the response is written":
            assert d.errors, "the server wrote the whole answer: the test did not hang up on it"
    finally:
        feed.go.set()
        d.close()
    out, err = capfd.readouterr()
    assert err == "" and out == "", err
