"""The dashboard's 3D view (host/dashboard/static/view3d.js, three.js vendored) in a real
headless Chromium (Debian's /usr/bin/chromium through Playwright; WebGL on SwiftShader,
the CPU's renderer): the robot walks from the floor onto a 15 mm plate, stops, and a
screenshot of the 3D canvas shows it standing there: the canvas is not blank, the
robot's magenta is at the middle of the canvas (the follow camera) and the height map's
colours, low and high, lie below it. The 2D views' additions are checked on the same
page: the scale bars, the side view's ground line, the map view's zoom, follow and pan.

Without a browser: the page's static files are served with the same checks as the page
(Host, Origin, token), the vendored files are three.js as the npm registry has it (their
hashes), and a built wheel carries them (package data).

The run is `mrowa host --fast`; the waits are for conditions on the page, each of which
also ends when the run does (a failure); the timeout only guards against a hang."""

import colorsys
import hashlib
import http.client
import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from mrowa.host.dashboard import server as dash

STATIC = Path(dash.__file__).parent / "static"
VENDOR = STATIC / "vendor" / "three"
# WebGL without a GPU: ANGLE on SwiftShader, asked for by name (newer Chromiums no longer
# fall back to it by themselves)
FLAGS = ["--headless", "--no-sandbox", "--disable-gpu", "--use-angle=swiftshader",
         "--enable-unsafe-swiftshader", "--no-first-run", "--disable-background-networking",
         "--disable-component-update", "--disable-sync"]
HANG_MS = 600_000
PLATE_Y_MM = 250.0          # the plate's edge: the robot starts on the floor before it
PLATE_MM = 15.0
SCENARIO = f"""commands = []
[scenario]
duration_s = 900
[terrain]
cell_mm = 10.0
x_range_mm = [-600.0, 600.0]
y_range_mm = [-400.0, 1400.0]
[[terrain.features]]
kind = "step"
direction = "+y"
start_mm = {PLATE_Y_MM}
height_mm = {PLATE_MM}
"""


# -- without a browser ---------------------------------------------------------------

def test_vendored_three_is_the_registry_s():
    """Each vendored file's sha256 is the one its README lists (copied from
    `npm pack three@0.187.0`), and the licence is beside them."""
    readme = (VENDOR / "README.md").read_text()
    rows = re.findall(r"^\| `([^`]+)` \| `[^`]+` \| `([0-9a-f]{64})` \|$", readme, re.M)
    assert {name for name, _ in rows} == {"three.module.js", "three.core.js", "LICENSE",
                                          "addons/controls/OrbitControls.js"}
    for name, digest in rows:
        assert hashlib.sha256((VENDOR / name).read_bytes()).hexdigest() == digest, name
    assert "MIT License" in (VENDOR / "LICENSE").read_text()
    assert "three.js authors" in (VENDOR / "LICENSE").read_text()


@pytest.fixture
def served():
    srv = dash.make_server(feed=None, token="T0KEN")
    dash.serve_in_thread(srv)
    yield srv
    srv.shutdown()
    srv.server_close()


def get(srv, path: str, headers: dict) -> tuple[int, str, bytes]:
    c = http.client.HTTPConnection("127.0.0.1", srv.port, timeout=30)
    c.request("GET", path, headers=headers)
    r = c.getresponse()
    out = r.status, r.getheader("Content-Type"), r.read()
    c.close()
    return out


def test_static_files_served_as_the_page_is(served):
    """Every file under static/ at /static/PATH with its type, with the token; without
    it, under another Host, or from another Origin: 403, as the page. No other path."""
    host = {"Host": f"127.0.0.1:{served.port}"}
    tok = {**host, "X-Mrowa-Token": "T0KEN"}
    files = [p for p in STATIC.rglob("*") if p.is_file() and p.name != "index.html"]
    assert len(files) >= 6
    for p in files:
        url = "/static/" + p.relative_to(STATIC).as_posix()
        code, ctype, body = get(served, url, tok)
        assert code == 200 and body == p.read_bytes(), url
        assert ctype.startswith("text/javascript" if p.suffix == ".js" else "text/plain"), (url, ctype)
    url = "/static/view3d.js"
    assert get(served, url + "?token=T0KEN", host)[0] == 200
    assert get(served, url, host)[0] == 403
    assert get(served, url + "?token=wrong", host)[0] == 403
    assert get(served, url, {**tok, "Host": f"evil.example:{served.port}"})[0] == 403
    assert get(served, url, {**tok, "Origin": "http://evil.example"})[0] == 403
    assert get(served, url, {**tok, "Origin": f"http://127.0.0.1:{served.port}"})[0] == 200
    for bad in ("/static/", "/static/../server.py", "/static/%2e%2e/server.py",
                "/static/vendor", "/static//view3d.js", "/server.py"):
        assert get(served, bad, tok)[0] == 404, bad


def test_package_carries_the_static_files(tmp_path):
    """An installed package has the page, view3d.js and the vendored three.js with its
    licence: setuptools' build_py (what a wheel is made of) copies them as package data
    of mrowa.host.dashboard (pyproject.toml)."""
    pytest.importorskip("setuptools", reason="SETUPTOOLS IS NOT IN THIS PYTHON, so the package data was not checked")
    root = STATIC.parents[2]
    r = subprocess.run([sys.executable, "-c", "import setuptools; setuptools.setup()", "build_py",
                        "-d", str(tmp_path / "lib")], capture_output=True, text=True, cwd=root)
    assert r.returncode == 0, r.stderr[-2000:]
    built = tmp_path / "lib" / "mrowa" / "host" / "dashboard" / "static"
    for p in STATIC.rglob("*"):
        if p.is_file():
            assert (built / p.relative_to(STATIC)).read_bytes() == p.read_bytes(), p


# -- in the browser ------------------------------------------------------------------

@pytest.fixture
def dashboard(tmp_path):
    sc = tmp_path / "plate.toml"
    sc.write_text(SCENARIO)
    err = tmp_path / "host.stderr"
    with err.open("w") as f:
        proc = subprocess.Popen([sys.executable, "-m", "mrowa", "host", str(sc), "--port", "0",
                                 "--fast"], stdout=subprocess.PIPE, stderr=f, text=True, cwd=tmp_path)
    line = proc.stdout.readline()
    m = re.search(r"http://127\.0\.0\.1:\d+/\?token=[\w-]+$", line.strip())
    if not m:
        proc.kill()
        proc.wait()
        pytest.fail(f"no dashboard address in {line!r}; stderr: {err.read_text()[-1500:]}")
    yield m.group(0)
    proc.terminate()
    proc.wait(timeout=120)
    assert "Traceback" not in err.read_text(), err.read_text()[-2000:]


def wait_for(page, condition: str, what: str) -> None:
    page.wait_for_function(f"(() => ({condition}) || /ended/.test(document.querySelector('#ended').textContent))()",
                           timeout=HANG_MS)
    assert page.evaluate(f"() => !!({condition})"), f"the run ended before {what}"


def ds(page, sel: str) -> dict:
    return page.evaluate(f"() => ({{...document.querySelector('{sel}').dataset}})")


def classify(rgb) -> str:
    """A pixel's class: 'robot' (the body's magenta, lit or shaded), 'low' / 'high' (the
    height colours' blue end / yellow-orange end: hue 240 ... 40), 'terrain' (any height
    colour), or '' (the background, the grid, the legs, the path)."""
    r, g, b = (v / 255 for v in rgb[:3])
    h, s, v = colorsys.rgb_to_hsv(r, g, b)
    h *= 360
    if s < 0.35 or v < 0.2:
        return ""
    if 295 <= h <= 340:
        return "robot"
    if 200 <= h <= 250:
        return "low"
    if 25 <= h <= 75:
        return "high"
    if 25 <= h <= 250:
        return "terrain"
    return ""


@pytest.mark.needs_tool("chromium")      # missing: a loud skip, or a failure under CI=true
def test_3d_view_shows_robot_on_mapped_terrain(dashboard, tmp_path):
    from PIL import Image
    from playwright import sync_api
    with sync_api.sync_playwright() as p:
        browser = p.chromium.launch(executable_path=shutil.which("chromium"), args=FLAGS)
        page = browser.new_page(viewport={"width": 1400, "height": 1000})
        errors, failed = [], []
        page.on("pageerror", lambda e: errors.append(str(e)))
        page.on("requestfailed", lambda r: failed.append(r.url))
        page.on("response", lambda r: r.status >= 400 and failed.append(f"{r.status} {r.url}"))
        page.goto(dashboard)
        wait_for(page, "document.querySelector('#view3dbox').dataset.frames > 0", "the 3D view drew")
        assert "error" not in ds(page, "#view3dbox"), ds(page, "#view3dbox")
        page.click("#forward")
        # onto the plate: the body's centre past its edge, cells mapped on it (high), then stop
        wait_for(page, f"+document.querySelector('#robot').dataset.y >= {PLATE_Y_MM + 60}", "the robot reached the plate")
        page.click("#stop")
        wait_for(page, "document.querySelector('#pose').dataset.drive === '0'", "the stop")
        wait_for(page, f"+document.querySelector('#scale3d').dataset.hi >= {PLATE_MM - 3}", "cells mapped on the plate")
        # standing: the step under way ended (not walking), three feet down or more; then
        # one more frame drawn
        wait_for(page, "(d => d.state !== '1' && +d.contacts >= 3)(document.querySelector('#view3dbox').dataset)",
                 "the robot stood")
        page.wait_for_function("(f) => +document.querySelector('#view3dbox').dataset.frames > f",
                               arg=int(ds(page, "#view3dbox")["frames"]), timeout=HANG_MS)
        box = ds(page, "#view3dbox")
        shots = Path(os.environ.get("MROWA_SCREENSHOT_DIR", tmp_path))
        shot = shots / "view3d.png"
        page.locator("#view3d").screenshot(path=str(shot))
        # the 2D views on the same page
        two_d = page.evaluate("""() => ({
            ground: document.querySelector('#sideground').dataset.z,
            groundLines: document.querySelectorAll('#sideground line').length,
            topBar: document.querySelector('#topscale text').textContent,
            mapBar: document.querySelector('#mapbar').dataset.mm,
            mapBarText: document.querySelector('#mapbar text').textContent,
            mode: document.querySelector('#map').dataset.mode,
            vb: document.querySelector('#map').getAttribute('viewBox')})""")
        map_zoom = map_follow_and_pan(page)
        page.screenshot(path=str(shots / "dashboard_3d.png"), full_page=True)
        browser.close()
    assert not errors, errors
    assert not failed, failed

    img = Image.open(shot).convert("RGB")
    w, h = img.size
    px = img.load()
    assert 640 <= w <= 644 and 480 <= h <= 484, (w, h)      # the canvas and its border
    # not blank: many colours, and much of it not the background
    colours = img.getcolors(maxcolors=w * h)
    assert len(colours) > 200, f"{len(colours)} colours: a blank canvas?"
    bg = max(colours)[1]
    assert sum(n for n, c in colours if c != bg) > 0.05 * w * h
    # the follow camera: the robot's centre drawn at the canvas's middle, its magenta there
    assert abs(float(box["robotU"]) - 0.5) < 0.02 and abs(float(box["robotV"]) - 0.5) < 0.02, box
    mid = [classify(px[x, y]) for x in range(int(0.35 * w), int(0.65 * w))
           for y in range(int(0.35 * h), int(0.65 * h))]
    robot = mid.count("robot")
    assert robot > 0.05 * len(mid), f"robot pixels at the middle: {robot} of {len(mid)}"
    # and nowhere far from it (it is the robot's colour alone)
    far = [classify(px[x, y]) for x in range(0, w, 2) for y in range(0, h, 2)
           if abs(x - w / 2) > 0.4 * w or abs(y - h / 2) > 0.4 * h]
    assert far.count("robot") < 0.01 * len(far)
    # the mapped terrain below the robot: low (the floor) and high (the plate) colours
    below = [classify(px[x, y]) for x in range(0, w) for y in range(int(0.55 * h), h)]
    n_low, n_high = below.count("low"), below.count("high")
    assert n_low > 0.003 * len(below) and n_high > 0.003 * len(below), (n_low, n_high, len(below))
    # the robot stands where the map is: its body over the plate's cells, at their height
    x, y, z = map(float, box["robot"].split())
    assert y > PLATE_Y_MM and z > PLATE_MM + 50, box

    assert two_d["groundLines"] == 1 and -140 < float(two_d["ground"]) < -60, two_d
    assert two_d["topBar"] == "200 mm" and two_d["mode"] == "fit", two_d
    assert two_d["mapBarText"] in (f"{two_d['mapBar']} mm", f"{float(two_d['mapBar']) / 1000:g} m"), two_d
    assert map_zoom["zoomed"]["mode"] == "follow" and map_zoom["zoomed"]["w"] < map_zoom["fit"]["w"], map_zoom
    assert abs(map_zoom["zoomed"]["cx"] - x) < 5 and abs(map_zoom["zoomed"]["cy"] - y) < 5, map_zoom   # it settles by a mm or two
    assert map_zoom["panned"]["mode"] == "free", map_zoom
    # dragged 60 px right over 300 px showing 200 mm: the view went 40 mm left
    assert map_zoom["panned"]["cx"] < map_zoom["zoomed"]["cx"] - 30, map_zoom
    assert map_zoom["refit"]["mode"] == "fit", map_zoom


def map_follow_and_pan(page) -> dict:
    """The map view: the wheel zooms in on the robot (follow), a drag pans (free),
    "fit all" shows the whole map again."""
    def view():
        return page.evaluate("""() => { const m = document.querySelector('#map'), vb = m.viewBox.baseVal;
            return {mode: m.dataset.mode, w: vb.width, cx: vb.x + vb.width / 2, cy: -(vb.y + vb.height / 2)}; }""")
    out = {"fit": view()}
    page.locator("#map").scroll_into_view_if_needed()
    r = page.locator("#map").bounding_box()
    cx, cy = r["x"] + r["width"] / 2, r["y"] + r["height"] / 2
    page.mouse.move(cx, cy)
    for _ in range(4):
        page.mouse.wheel(0, -100)
    # follow: the next poll puts the robot in the middle
    wait_for(page, """(() => { const m = document.querySelector('#map'), vb = m.viewBox.baseVal, r = document.querySelector('#maprobot').dataset;
        return m.dataset.mode === 'follow' && Math.abs(vb.x + vb.width / 2 - r.x) < 1 && Math.abs(vb.y + vb.height / 2 + +r.y) < 1; })()""",
             "the map followed the robot")
    out["zoomed"] = view()
    page.mouse.down()
    page.mouse.move(cx + 60, cy, steps=6)
    page.mouse.up()
    out["panned"] = view()
    page.click("#mapfit")
    wait_for(page, "document.querySelector('#map').dataset.mode === 'fit'", "fit all")
    out["refit"] = view()
    return out
