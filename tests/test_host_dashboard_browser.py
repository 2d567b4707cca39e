"""The dashboard in a real headless Chromium (Debian's /usr/bin/chromium, driven by
Playwright's Python API; no browser download): the page loads, the robot stands though
its scenario scripts a walk (`mrowa host` starts idle), the robot moves on it, a button
changes the robot's motion, turn left turns it and stop stops it, each press is shown
taken once the robot's telemetry says so and the command count rises by one a press,
never with the heartbeats, the leg table's faults have their legend, the attitude panel
shows the robot's estimate
beside the simulator's truth and they agree, the map view holds every mapped cell once
the map has outgrown the top view, a screenshot is saved. Before that, other pages in the
same browser try it: the page under a rebound name (DNS rebinding) and a command sent
from another origin are refused, and the robot has taken no command.

The run is `mrowa host --fast` (not paced to the wall clock), so the waits below are
for conditions on the page; each also ends when the run does (the page says so), and
the timeout is only a guard against a hang."""

import json
import os
import re
import shutil
import subprocess
import sys
import threading
import urllib.request
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from pathlib import Path
from urllib.parse import urlsplit

import pytest

FLAGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
         "--disable-background-networking", "--disable-component-update", "--disable-sync",
         "--host-resolver-rules=MAP evil.example 127.0.0.1"]     # a name rebound to us
HANG_MS = 600_000           # a hang guard, not a bound: the run's end fails the test first
AGREE_DEG = 2.0             # estimate vs truth, roll, pitch and yaw
TURNED_DEG = 15.0           # turn left: the heading up by this (a drive chunk turns 20°)
# stopped: what the body may move over the second after the page says so (the truth).
# The last tripod is still landing then, so the body settles by a millimetre or two
# (1.4 mm seen on a loaded machine, where the page reads the stop earlier in the step);
# walking it moves 15-25 mm a second, turning 5° or more
STILL_MM, STILL_DEG = 3.0, 0.5
SETTLE_MM, SETTLE_DEG = 12.0, 2.0   # and its estimate: the leg odometry re-anchors the
                            # last feet down after the walk's end (up to 6.4 mm, 0.55° seen with
                            # the truth still: where the stop lands in the step varies, the
                            # presses being the browser's): the truth's stillness above is the proof


# Debian's browser, no download; missing, the module skips loudly, or fails under CI=true
pytestmark = pytest.mark.needs_tool("chromium")


@pytest.fixture
def dashboard(tmp_path):
    # a walk that `mrowa host` does not run; a flat floor, so the turn is not made with
    # the front feet on the default course's step (at 0.6 m: the walk ends near it)
    sc = tmp_path / "scripted.toml"
    sc.write_text('[[commands]]\nat_s = 0.1\nwalk_mm = 2000\n[scenario]\nduration_s = 120\n'
                  '[terrain]\ncell_mm = 10.0\nx_range_mm = [-1000.0, 1000.0]\n'
                  'y_range_mm = [-1000.0, 2000.0]\n')
    err = tmp_path / "host.stderr"       # a file, not a pipe nobody reads that could fill up
    with err.open("w") as f:
        proc = subprocess.Popen([sys.executable, "-m", "mrowa", "host", str(sc), "--port", "0",
                                 "--fast"], stdout=subprocess.PIPE, stderr=f, text=True, cwd=tmp_path)
    line = proc.stdout.readline()                 # the address: the server is up
    m = re.search(r"http://127\.0\.0\.1:\d+/\?token=[\w-]+$", line.strip())
    if not m:
        proc.kill()
        proc.wait()
        pytest.fail(f"no dashboard address with its token in {line!r}; stderr: {err.read_text()[-1500:]}")
    yield m.group(0)
    proc.terminate()
    proc.wait(timeout=120)
    assert "Traceback" not in err.read_text(), err.read_text()[-2000:]    # the browser's hang-ups included

@pytest.fixture
def elsewhere():
    """Another site's page: http://evil.example:PORT/ (the browser resolves the name to
    127.0.0.1), an empty page whose script the test writes."""
    class Page(BaseHTTPRequestHandler):
        def do_GET(self):
            body = b"<!doctype html><title>elsewhere</title>"
            self.send_response(200)
            self.send_header("Content-Type", "text/html")
            self.send_header("Content-Length", str(len(body)))
            self.end_headers()
            self.wfile.write(body)

        def log_message(self, *args):
            pass
    server = ThreadingHTTPServer(("127.0.0.1", 0), Page)
    threading.Thread(target=server.serve_forever, daemon=True).start()
    yield f"http://evil.example:{server.server_address[1]}/"
    server.shutdown()
    server.server_close()


def listening_on(port: int) -> list[str]:
    """The local addresses of the sockets listening on TCP `port`, IPv4 and IPv6, as the
    kernel lists them (/proc/net/tcp, tcp6: address hex, state 0A is LISTEN)."""
    import ipaddress
    out = []
    for name, width in (("/proc/net/tcp", 8), ("/proc/net/tcp6", 32)):
        try:
            lines = Path(name).read_text().splitlines()[1:]
        except FileNotFoundError:
            continue
        for line in lines:
            f = line.split()
            addr, p = f[1].split(":")
            if f[3] == "0A" and int(p, 16) == port:
                raw = bytes.fromhex(addr)        # the kernel's words, each little-endian
                raw = b"".join(raw[i:i + 4][::-1] for i in range(0, len(raw), 4))
                out.append(str(ipaddress.ip_address(raw)))
    return out


def state(dashboard: str) -> dict:
    return json.loads(urllib.request.urlopen(dashboard.replace("/?", "/state?"), timeout=60).read())


def foreign_pages_are_refused(browser, dashboard: str, elsewhere: str) -> None:
    """The dashboard's port under another name, even with the token (DNS rebinding), its
    address without the token, and a command posted from another site's page the way a
    form posts (no CORS preflight; the token leaked to it, even): all refused, and no
    command reached the robot."""
    url = urlsplit(dashboard)
    page = browser.new_page()
    assert page.goto(dashboard.replace("127.0.0.1", "evil.example")).status == 403
    assert page.text_content("body").startswith("Host: ")
    assert page.goto(f"{url.scheme}://{url.netloc}/").status == 403
    page.goto(elsewhere)
    got = page.evaluate("""async (target) => {
        const r = await fetch(target, {method: "POST", mode: "no-cors",
                  headers: {"Content-Type": "text/plain"}, body: JSON.stringify({button: "forward"})});
        return r.type;     // opaque: the answer is not this page's to read; it has arrived
    }""", dashboard.replace("/?", "/command?"))
    assert got == "opaque"
    page.close()
    assert state(dashboard)["sent"] == [], "a command from another page reached the robot"


def wait_for(page, condition: str, what: str) -> None:
    """Wait until the JS expression `condition` holds, or the run ends (a failure)."""
    page.wait_for_function(f"(() => ({condition}) || /ended/.test(document.querySelector('#ended').textContent))()",
                           timeout=HANG_MS)
    assert page.evaluate(f"() => !!({condition})"), f"the run ended before {what}"


def robot_y(page) -> float:
    return float(page.get_attribute("#robot", "data-y"))


def pose(page) -> dict:
    """The robot's estimate as the page shows it, one snapshot: x, y mm, yaw °, t ms."""
    return page.evaluate("""() => { const r = document.querySelector('#robot').dataset,
        p = document.querySelector('#pose').dataset;
        return {x: +r.x, y: +r.y, yaw: +p.yaw, t: +p.t}; }""")


def taken(page) -> int:
    return int(page.get_attribute("#commands", "data-taken"))


def heartbeats(page) -> int:
    return int(page.get_attribute("#commands", "data-heartbeats"))


def press(page, button: str, count: int) -> None:
    """Click, see the press marked taken from the robot's telemetry, and the robot's count
    of commands taken at `count`: one more than before the click."""
    assert taken(page) == count - 1
    page.click(f"#{button}")
    wait_for(page, f"document.querySelector('#{button}').dataset.ack === 'taken'",
             f"{button} shown taken")
    assert page.get_attribute("#ack", "data-status") == "taken"
    assert int(page.get_attribute("#ack", "data-n")) == count
    wait_for(page, f"+document.querySelector('#commands').dataset.taken >= {count}",
             f"the robot's count at {count}")
    assert taken(page) == count, f"{button}: the count moved by more than the press"


def heartbeats_leave_the_count(page) -> None:
    """Two more PINGs sent while driving, and the robot's count of commands as it was."""
    n, hb = taken(page), heartbeats(page)
    wait_for(page, f"+document.querySelector('#commands').dataset.heartbeats >= {hb + 2}",
             "two more heartbeats")
    t = pose(page)["t"]
    wait_for(page, f"+document.querySelector('#pose').dataset.t >= {t + 300}", "telemetry after them")
    assert taken(page) == n, "heartbeats moved the command count"


def activity(page) -> str:
    return page.get_attribute("#activity", "data-activity")


def attitude_agrees(page, when: str) -> dict:
    """The panel's numbers (one snapshot, read at once): an estimate and a truth for the
    same moment, within AGREE_DEG on each axis."""
    a = page.evaluate("() => ({...document.querySelector('#attitude').dataset})")
    for k in ("Roll", "Pitch", "Yaw"):
        est, truth, diff = float(a["est" + k]), float(a["truth" + k]), float(a["diff" + k])
        assert abs(diff) <= AGREE_DEG, f"{when}: {k.lower()} estimate {est}° vs truth {truth}°"
    assert abs(float(a["truthT"]) - float(a["estT"])) <= 100, f"{when}: times {a}"
    return a


# every drawn cell's box against the view's box, in screen pixels (what is on the canvas)
CELLS_OUTSIDE = """(view, cells) => {
  const box = document.querySelector(view).getBoundingClientRect();
  const rects = [...document.querySelectorAll(cells)];
  const out = rects.filter(r => { const b = r.getBoundingClientRect();
    return b.left < box.left - 0.5 || b.right > box.right + 0.5 || b.top < box.top - 0.5 || b.bottom > box.bottom + 0.5; });
  return {n: rects.length, outside: out.length};
}"""


def test_dashboard_in_chromium(dashboard, elsewhere, tmp_path):
    from playwright import sync_api     # a test dependency: missing is a failure, not a skip
    with sync_api.sync_playwright() as p:
        # launch() gives Chromium a fresh, empty temporary profile itself
        browser = p.chromium.launch(executable_path=shutil.which("chromium"), args=FLAGS)
        # the page is served on the loopback address alone, whatever the machine's others
        assert listening_on(urlsplit(dashboard).port) == ["127.0.0.1"]
        foreign_pages_are_refused(browser, dashboard, elsewhere)
        page = browser.new_page(viewport={"width": 1400, "height": 900})
        errors = []
        page.on("pageerror", lambda e: errors.append(str(e)))
        page.goto(dashboard)
        assert "MRÓWA" in page.title()
        page.wait_for_selector("#robot[data-y]", timeout=HANG_MS)
        assert page.locator("circle.foot").count() == 6
        assert page.locator("#legs tbody tr").count() == 6
        # standing: the estimate beside the simulator's truth, labelled as such
        wait_for(page, "document.querySelector('#attitude').dataset.truthRoll !== undefined",
                 "the truth reached the page")
        attitude_agrees(page, "standing")
        assert "simulator" in page.text_content("#truthnote")
        assert page.locator("#bar-roll .est").count() == 1 and page.locator("#bar-roll .truth").count() == 1
        # the scenario's walk is due at 0.1 s: `mrowa host` does not run it, the robot stands
        wait_for(page, "+document.querySelector('#pose').dataset.t >= 2000", "2 s of the run")
        still = pose(page)
        assert abs(still["y"]) < 1.0 and activity(page) == "standing", still
        assert taken(page) == 0 and heartbeats(page) == 0
        # the faults' legend names every flag, each cell its own in a tooltip
        legend = page.text_content("#faultlegend")
        assert all(f in legend for f in ("overcurrent", "limit", "watchdog", "ESTOP", "rx-error")), legend
        assert page.get_attribute("#legs tbody tr td:last-child", "title")
        y0 = robot_y(page)
        assert page.get_attribute("#pose", "data-drive") == "0"
        press(page, "forward", 1)                         # the button changes the motion
        wait_for(page, "document.querySelector('#pose').dataset.drive === '1'", "drive mode")
        assert activity(page) == "walking"
        for k in (1, 2, 3):                               # walking: every 100 mm
            wait_for(page, f"+document.querySelector('#robot').dataset.y >= {y0 + 100 * k}",
                     f"the robot walked {100 * k} mm")
            attitude_agrees(page, f"walking, {100 * k} mm")
        assert page.locator("#cells rect").count() > 6    # the map grew under it
        # walk on until the map has outgrown the old, robot-centred view ...
        wait_for(page, f"({CELLS_OUTSIDE})('#top', '#cells rect').outside > 0",
                 "the map outgrew the top view")
        # ... and the map view still draws every cell, the robot and its path inside it
        got = page.evaluate(f"""() => {{
            const f = {CELLS_OUTSIDE};
            return {{cells: f('#map', '#mapcells rect'), drawn: +document.querySelector('#map').dataset.cells,
                     robot: f('#map', '#maprobot polygon'), trail: f('#map', '#maptrail'),
                     top: document.querySelectorAll('#cells rect').length,
                     lo: document.querySelector('#mapscale').dataset.lo,
                     hi: document.querySelector('#mapscale').dataset.hi,
                     labels: document.querySelector('#scalelo').textContent + ' ' + document.querySelector('#scalehi').textContent}};
        }}""")
        assert got["cells"]["n"] == got["drawn"] == got["top"] > 6, got
        assert got["cells"]["outside"] == 0, f"map cells drawn outside the map view: {got}"
        assert got["robot"] == {"n": 1, "outside": 0} and got["trail"] == {"n": 1, "outside": 0}, got
        assert float(got["lo"]) < float(got["hi"]) and got["labels"].count("mm") == 2, got
        attitude_agrees(page, "walking, map outgrew the top view")
        heartbeats_leave_the_count(page)
        press(page, "stop", 2)
        wait_for(page, "document.querySelector('#pose').dataset.drive === '0'", "the stop")
        wait_for(page, "document.querySelector('#activity').dataset.activity === 'stopped'", "stopped")
        # turn left: the heading changes, then stop: the walk stops
        yaw0 = pose(page)["yaw"]
        press(page, "left", 3)
        wait_for(page, "document.querySelector('#activity').dataset.activity === 'turning'", "turning")
        wait_for(page, f"+document.querySelector('#pose').dataset.yaw >= {yaw0 + TURNED_DEG}",
                 f"the heading up by {TURNED_DEG}°")
        attitude_agrees(page, "turning left")
        heartbeats_leave_the_count(page)
        press(page, "stop", 4)
        wait_for(page, "document.querySelector('#activity').dataset.activity === 'stopped'",
                 "the turn stopped")
        a, ta = pose(page), state(dashboard)["attitude"]["truth"]
        assert a["yaw"] >= yaw0 + TURNED_DEG
        wait_for(page, f"+document.querySelector('#pose').dataset.t >= {a['t'] + 1000}",
                 "a second of the run after the stop")
        b, tb = pose(page), state(dashboard)["attitude"]["truth"]
        assert tb["t_ms"] - ta["t_ms"] >= 900, (ta, tb)
        # the robot stands (the simulator's truth), and the page's estimate with it
        assert abs(tb["x_mm"] - ta["x_mm"]) < STILL_MM and abs(tb["y_mm"] - ta["y_mm"]) < STILL_MM, (ta, tb)
        assert abs(tb["yaw_deg"] - ta["yaw_deg"]) < STILL_DEG, (ta, tb)
        assert abs(b["x"] - a["x"]) < SETTLE_MM and abs(b["y"] - a["y"]) < SETTLE_MM, (a, b)
        assert abs(b["yaw"] - a["yaw"]) < SETTLE_DEG and activity(page) == "stopped", (a, b)
        assert taken(page) == 4
        assert state(dashboard)["sent"] == ["forward", "stop", "left", "stop"]    # the page's own
        # no leg has shown a fault (JOINT_LIMIT latched from 0.8 s on was a firmware bug)
        flags = page.evaluate("() => [...document.querySelectorAll('#legs tbody td:last-child')].map(c => +c.dataset.flags)")
        assert flags == [0] * 6, flags
        out = Path(os.environ.get("MROWA_SCREENSHOT_DIR", tmp_path)) / "dashboard.png"
        page.screenshot(path=str(out), full_page=True)
        browser.close()
    assert not errors, errors
    assert out.stat().st_size > 0
