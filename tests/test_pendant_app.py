"""The teach pendant in a real browser: Playwright driving Debian's chromium (software WebGL).

One pendant (the simulated Panda with an obstacle, its loop in real time) and one page serve
the whole module; the tests run in file order, each on what the last left (the drag leaves
the TCP moved, Store pose a waypoint...), and wait for values, never for frame rates.

``make test`` sets LEADTHROUGH_BROWSER_TESTS=required: then a missing viser, Playwright or
chromium fails the module instead of skipping it.
"""

from __future__ import annotations

import importlib
import io
import math
import os
import time
from pathlib import Path

import numpy as np
import pytest

REQUIRED = os.environ.get("LEADTHROUGH_BROWSER_TESTS") == "required"
CHROMIUM = "/usr/bin/chromium"
CHROMIUM_ARGS = ["--no-sandbox", "--use-angle=swiftshader", "--disable-background-networking",
                 "--disable-component-update", "--disable-sync", "--no-first-run", "--disable-quic"]
VIEWPORT = {"width": 1200, "height": 760}
NOTIFICATIONS = 330  # [px] the notifications' column on the left of the scene
WAIT = 90.0  # [s] the longest wait for a value (a loaded 2-core CI machine)
DRAG_PIXELS = 24.0  # [px] the handle's drag along +x on the screen (~8 cm at the initial camera)


def _need(module: str):
    if REQUIRED:  # make test: missing is a failure, not a skip
        return importlib.import_module(module)
    return pytest.importorskip(module)


viser = _need("viser")
playwright_sync = _need("playwright.sync_api")
if not Path(CHROMIUM).exists():
    if REQUIRED:
        raise RuntimeError(f"{CHROMIUM} is missing: `make test` installs it (apt-get install chromium)")
    pytest.skip(f"{CHROMIUM} is missing", allow_module_level=True)

from test_export import parse  # noqa: E402  (the RAPID grammar helpers)

from leadthrough.pendant.app import PendantApp  # noqa: E402
from leadthrough.pendant.scene import CAMERA_LOOK_AT, CAMERA_POSITION  # noqa: E402
from leadthrough.scenario import scenario_from_dict  # noqa: E402
from leadthrough.teach.export import RAPID_GRAMMAR  # noqa: E402
from leadthrough.teach.program import Waypoint  # noqa: E402

SCENARIO = {
    "name": "browser", "duration": 3600.0, "robot": {"model": "panda"},
    "controller": {"friction": "nominal", "clearance": 0.05},
    "obstacles": [{"box": {"center": [0.22, -0.21, 0.64], "size": [0.2, 0.1, 0.3]}}],
}


def wait_until(predicate, what: str, timeout: float = WAIT, every: float = 0.05):
    deadline = time.monotonic() + timeout
    while True:
        value = predicate()
        if isinstance(value, np.ndarray) or (value is not None and bool(value)):
            return value
        if time.monotonic() > deadline:
            raise AssertionError(f"timed out after {timeout:g} s waiting for {what}")
        time.sleep(every)


def quat_to_matrix(wxyz) -> np.ndarray:
    w, x, y, z = wxyz
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                     [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                     [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])


def project(camera, points: np.ndarray, box: dict) -> np.ndarray:
    """World points [m] (k, 3) -> page pixels (k, 2) with the camera the page reported (OpenCV
    convention, vertical fov [rad]) inside the canvas' bounding box."""
    rotation = quat_to_matrix(camera.wxyz)
    local = (np.atleast_2d(points) - camera.position) @ rotation  # R^T (p - c), row-wise
    f = 0.5 * camera.image_height / math.tan(0.5 * camera.fov)
    u = 0.5 * camera.image_width + f * local[:, 0] / local[:, 2]
    v = 0.5 * camera.image_height + f * local[:, 1] / local[:, 2]
    return np.stack([box["x"] + u * box["width"] / camera.image_width,
                     box["y"] + v * box["height"] / camera.image_height], axis=1)


@pytest.fixture(scope="module")
def app(tmp_path_factory):
    out = tmp_path_factory.mktemp("pendant")
    pendant = PendantApp(scenario_from_dict(SCENARIO), port=0, out_dir=out, meshes="collision", lite=True)
    pendant.start()
    try:
        pendant.wait_ready(WAIT)
        yield pendant
    finally:
        pendant.stop()


@pytest.fixture(scope="module")
def browser():
    with playwright_sync.sync_playwright() as p:
        b = p.chromium.launch(executable_path=CHROMIUM, headless=True, args=CHROMIUM_ARGS)
        yield b
        b.close()


@pytest.fixture(scope="module")
def context(browser, app):
    ctx = browser.new_context(viewport=VIEWPORT, accept_downloads=True)
    # clicks, screenshots and downloads wait as long as the waits for values: software WebGL on a
    # loaded 2-core machine renders at ~2 frames/s, and a click's round trips then took > 30 s
    ctx.set_default_timeout(WAIT * 1e3)
    foreign = []

    def local_only(route):  # the page works offline: everything comes from the pendant
        if route.request.url.startswith(f"http://127.0.0.1:{app.port}"):
            route.continue_()
        else:
            foreign.append(route.request.url)
            route.abort()

    ctx.route("**/*", local_only)
    ctx.foreign_requests = foreign
    yield ctx
    ctx.close()


@pytest.fixture(scope="module")
def page(context, app):
    page = context.new_page()
    page.goto(f"http://127.0.0.1:{app.port}/")
    return page


def controller(app):
    """The controlling page's client, once its camera is the initial one (it animates there)."""
    client = wait_until(lambda: app.server.get_clients().get(app.controller_id), "the controlling page")
    wait_until(lambda: np.allclose(client.camera.position, CAMERA_POSITION, atol=1e-3)
               and np.allclose(client.camera.look_at, CAMERA_LOOK_AT, atol=1e-3), "the page's camera")
    return client


def scene_box(page) -> dict:
    """The 3-D view's canvas (the largest: the plots are canvases too), once it has a size."""
    def largest():
        boxes = page.evaluate("() => Array.from(document.querySelectorAll('canvas'), c => {"
                              "const r = c.getBoundingClientRect();"
                              "return {x: r.x, y: r.y, width: r.width, height: r.height}; })")
        best = max(boxes, key=lambda b: b["width"] * b["height"], default=None)
        return best if best and best["width"] > 100 else None
    return wait_until(largest, "the scene's canvas", every=0.2)


def loop_state(app, state: int, what: str, timeout: float = WAIT):
    """Until the loop's controller is in ``state``; on a time-out, what the loop did meanwhile."""
    seen, last = {}, None
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        last = app.loop.read()
        if int(last.state) == state:
            return last
        seen[int(last.state)] = seen.get(int(last.state), 0) + 1
        time.sleep(0.05)
    raise AssertionError(
        f"timed out after {timeout:g} s waiting for {what}: states seen {seen}, grabbed {app.grabbed}, "
        f"handle {np.round(app.handle_position, 4)}, tcp {np.round(last.tcp_position, 4)}, "
        f"push {np.round(last.push, 2)}, wrench {np.round(last.wrench, 2)}, at_rest {last.at_rest}, "
        f"enabled {last.enabled}, status {last.status}, tcp_speed {last.tcp_speed:.2e}, "
        f"late {last.late_cycles:g}, overruns {last.overruns:g}, page_rate {app.page_rate:.1f} Hz")


def watch_text(page, text: str) -> None:
    """Record in the page whether ``text`` was ever shown: a state the loop leaves within a
    second (the arm catches up with the handle) may be on the page for less than a poll's gap."""
    page.evaluate("""(t) => {
        window.__seen = window.__seen || {};
        window.__seen[t] = false;
        const check = () => { if (document.body.textContent.includes(t)) window.__seen[t] = true; };
        new MutationObserver(check).observe(document.body, {subtree: true, childList: true, characterData: true});
        check();
    }""", text)


def was_shown(page, text: str) -> bool:
    return bool(page.evaluate("(t) => window.__seen && window.__seen[t]", text))


def hold(page, name: str):
    box = page.get_by_role("button", name=name, exact=True).bounding_box()
    page.mouse.move(box["x"] + box["width"] / 2, box["y"] + box["height"] / 2)
    page.mouse.down()


# -- the tests, in order ---------------------------------------------------------------------------
def test_page_connects_and_enable_shows_stop(page, app):
    page.get_by_text("#0 Disabled", exact=True).wait_for(timeout=WAIT * 1e3)
    assert app.loop.read().state == 0.0
    hold(page, "Enable")  # hold-to-run: pressed, the enabling device is held
    try:
        page.get_by_text("#1 Stop", exact=True).wait_for(timeout=WAIT * 1e3)
        wait_until(lambda: app.loop.read().enabled == 1.0, "the loop to see the enabling device held")
    finally:
        page.mouse.up()
    page.get_by_text("#0 Disabled", exact=True).wait_for(timeout=WAIT * 1e3)  # released: disabled again
    wait_until(lambda: app.loop.read().enabled == 0.0, "the loop to see the enabling device released")


def test_robot_renders(page, app):
    """The screenshot has robot pixels: the robot's orange (its collision meshes' colour), where
    the robot's links project with the page's camera, and gone when the robot is hidden."""
    client = controller(app)
    box = scene_box(page)
    links = np.vstack([app.model.capsule_segments(app.loop.read().q).reshape(-1, 3), np.zeros((1, 3))])
    pixels = project(client.camera, links, box)
    lo, hi = pixels.min(axis=0) - 60, pixels.max(axis=0) + 60
    scene = np.zeros((VIEWPORT["height"], VIEWPORT["width"]), dtype=bool)  # the canvas, not the panel
    scene[int(box["y"]):int(box["y"] + box["height"]), NOTIFICATIONS:int(box["x"] + box["width"])] = True
    shown = orange(stable_screenshot(page, scene)) & scene
    assert shown.sum() > 2000, f"only {shown.sum()} robot pixels"
    ys, xs = np.nonzero(shown)
    inside = (xs >= lo[0]) & (xs <= hi[0]) & (ys >= lo[1]) & (ys <= hi[1])
    assert inside.mean() > 0.95, f"robot pixels outside the robot's projected box {lo}-{hi}"
    app.scene.robot.visible = False
    try:
        wait_until(lambda: (orange(stable_screenshot(page, scene)) & scene).sum() < 0.05 * shown.sum(),
                   "the robot's pixels to go when the robot is hidden", every=0.5)
    finally:
        app.scene.robot.visible = True


def orange(image: np.ndarray) -> np.ndarray:
    """Pixels of the robot's orange, lit or shaded (not the grid's grey, the obstacle's blue,
    the handle's red, green and blue)."""
    r, g, b = image[..., 0], image[..., 1], image[..., 2]
    return (r > 90) & (g > 0.3 * r) & (g < 0.8 * r) & (b < 0.45 * r)


def stable_screenshot(page, mask, timeout: float = WAIT) -> np.ndarray:
    """A screenshot whose ``mask`` region no longer changes (the render has settled)."""
    deadline = time.monotonic() + timeout
    last = _image(page.screenshot(timeout=WAIT * 1e3))
    while True:
        time.sleep(0.3)
        now = _image(page.screenshot(timeout=WAIT * 1e3))
        if ((np.abs(now - last).sum(axis=2) > 60) & mask).sum() < 100 or time.monotonic() > deadline:
            return now
        last = now


def _image(png: bytes) -> np.ndarray:
    from PIL import Image

    return np.asarray(Image.open(io.BytesIO(png)).convert("RGB")).astype(int)


def test_store_pose_adds_a_row(page, app):
    page.get_by_role("button", name="Store pose", exact=True).click()
    page.get_by_role("cell", name="p1", exact=True).wait_for(timeout=WAIT * 1e3)
    assert [w.name for w in app.program.waypoints] == ["p1"]
    w = app.program.waypoints[0]
    snap = app.loop.read()
    assert np.allclose(w.q, snap.q, atol=2e-3)  # stored at rest: the commanded q, where the arm is
    assert np.allclose(w.position, app.model.tcp_pose(w.q).position, atol=1e-9)


# two reruns: in a fresh clone (2026-12-25, 05:11-05:17 UTC) the loop ran 47 cycles late and 7
# overran, the drag left the handle 9 mm out, and no axis was taken within the wait
@pytest.mark.flaky(reruns=2)
def test_dragging_the_handle_along_x_moves_the_tcp_along_x(page, app):
    client = controller(app)
    handle = app.controls.handle
    snap = app.loop.read()
    p0 = np.array(snap.tcp_position)
    wait_until(lambda: np.linalg.norm(np.asarray(handle.position) - p0) < 1e-3, "the handle at the TCP")
    box = scene_box(page)
    axis = np.array([1.0, 0.0, 0.0])
    start, ahead = project(client.camera, np.array([p0 + 0.5 * handle.scale * axis,
                                                    p0 + 0.5 * handle.scale * axis + 0.1 * axis]), box)
    step = (ahead - start) / np.linalg.norm(ahead - start)  # +x on the screen, per pixel
    watch_text(page, "#2 Translate X")
    page.mouse.move(*start)
    time.sleep(0.3)
    page.mouse.down()
    try:
        # one quick drag of ~8 cm, so the arm follows in one motion: dragged in slow bursts, the
        # TCP stops and starts every centimetre, and beside the box the redundancy turns joints
        # 1 and 3 against each other until the observer is damped (s_min 0.029 at x = 0.56 m),
        # where no new axis is taken
        end = start + DRAG_PIXELS * step
        page.mouse.move(*end, steps=8)
        wait_until(lambda: app.grabbed, "the handle to be grabbed")
        for _ in range(int(WAIT / 2.0)):
            try:
                loop_state(app, 2, "the loop in Translate X", timeout=2.0)
                break
            except AssertionError:
                # a loaded page can leave its last drag updates unsent (the fresh-clone run of
                # 2026-12-25: the handle 9 mm out instead of 8 cm, 2.6 N, no axis taken for
                # 7 s): a pixel back and forth makes it send the handle's position again
                page.mouse.move(*(end - step), steps=1)
                page.mouse.move(*end, steps=1)
        else:
            loop_state(app, 2, "the loop in Translate X", timeout=2.0)
        wait_until(lambda: was_shown(page, "#2 Translate X"), "the page to show #2 Translate X")
        moved = wait_until(lambda: (s := app.loop.read()).tcp_position[0] > p0[0] + 0.03 and s,
                           "the TCP to move 3 cm along +x")
        dy, dz = moved.tcp_position[1:] - p0[1:]
        assert abs(dy) < 2e-3 and abs(dz) < 2e-3, f"the TCP left the x line by {dy:.4f}, {dz:.4f} m"
        # the spring pulls along +x (how far it is stretched depends on how fast the page's drag
        # reaches the server: under load the TCP was 9 mm behind the handle, 2.6 N)
        assert moved.push[0] > 1.0 and moved.push[0] > 0.9 * np.linalg.norm(moved.push[:3])
    finally:
        page.mouse.up()
    wait_until(lambda: not app.grabbed, "the handle released")
    page.get_by_text("#0 Disabled", exact=True).wait_for(timeout=WAIT * 1e3)  # released: no push, no enable
    wait_until(lambda: not app.loop.read().push.any(), "no push once released")
    page.get_by_role("button", name="Store pose", exact=True).click()
    page.get_by_role("cell", name="p2", exact=True).wait_for(timeout=WAIT * 1e3)
    assert app.program.waypoints[1].position[0] > p0[0] + 0.03


def test_export_downloads_rapid_that_the_grammar_accepts(page, app, tmp_path):
    with page.expect_download(timeout=WAIT * 1e3) as download:
        page.get_by_role("button", name="Export", exact=True).click()
    path = tmp_path / download.value.suggested_filename
    download.value.save_as(str(path))
    assert path.suffix == ".mod"
    lines = parse(RAPID_GRAMMAR, path.read_text())
    targets = {g["name"]: [float(v) for v in g["trans"].split(", ")] for rule, g in lines if rule == "robtarget"}
    moves = [g["target"] for rule, g in lines if rule == "move"]
    assert moves == [f"rt_{w.name}" for w in app.program.waypoints]
    for w in app.program.waypoints:
        assert np.allclose(targets[f"rt_{w.name}"], w.position * 1e3, atol=1e-3)  # mm


def test_save_writes_the_program_file(page, app):
    from leadthrough.teach.program import Program

    page.get_by_role("button", name="Save", exact=True).click()
    path = app.out_dir / "program.toml"
    wait_until(path.exists, "program.toml")
    saved = Program.load(path)
    assert [w.name for w in saved.waypoints] == [w.name for w in app.program.waypoints]


def test_a_forced_protective_stop_shows_and_reset_clears_it(page, app):
    page.get_by_role("button", name="Simulate collision", exact=True).click()
    page.get_by_text("PROTECTIVE STOP", exact=True).wait_for(timeout=WAIT * 1e3)
    page.get_by_text("Protective stop", exact=True).first.wait_for(timeout=WAIT * 1e3)  # the notification
    assert app.loop.read().protective_stop == 1.0
    wait_until(lambda: (s := app.loop.read()).at_rest == 1.0 and not s.push.any(), "rest, the collision over")
    page.get_by_role("button", name="Reset", exact=True).click()
    page.get_by_text("PROTECTIVE STOP", exact=True).wait_for(state="detached", timeout=WAIT * 1e3)
    assert app.loop.read().protective_stop == 0.0


def test_replay_plays_the_program_and_refuses_a_colliding_one(page, app):
    page.get_by_role("button", name="Replay", exact=True).click()
    wait_until(lambda: app.last_replay is not None and app.last_replay.get("phase") == "finished",
               "the replay to finish")
    assert app.last_replay["status"] == "ok", app.last_replay
    page.get_by_text("Replay finished", exact=True).first.wait_for(timeout=WAIT * 1e3)
    last = app.program.waypoints[-1]
    wait_until(lambda: np.linalg.norm(app.loop.read().tcp_position - last.position) < 1e-3,
               "the TCP at the last waypoint")
    # a program through the obstacle: refused before anything moves, naming the waypoint
    inside = Waypoint.from_pose("bad", "linear", last.q, [0.22, -0.21, 0.60], last.rotation, speed=0.1)
    with app.lock:
        app.program.add(inside)
        app._program_changed()
    before = app.loop.read().q.copy()
    page.get_by_role("button", name="Replay", exact=True).click()
    wait_until(lambda: app.last_replay.get("phase") == "refused", "the replay to be refused")
    assert app.last_replay["name"] == "bad" and "'bad'" in app.last_replay["message"]
    page.get_by_text("Replay refused", exact=True).first.wait_for(timeout=WAIT * 1e3)
    assert np.allclose(app.loop.read().q, before, atol=1e-3)  # nothing moved
    page.get_by_text(f"#{len(app.program)} bad", exact=True).wait_for(timeout=WAIT * 1e3)  # its row
    with app.lock:
        app.edit_row(len(app.program) - 1, "✕")
    page.get_by_role("cell", name="bad", exact=True).wait_for(state="detached", timeout=WAIT * 1e3)


def test_the_loop_keeps_time_with_a_browser_connected(app):
    snap = app.loop.read()
    # what is reported (docs/pendant.md): the values exist and add up; their size is the machine's
    assert snap.cycles > 0 and 0 <= snap.late_cycles and 0 <= snap.overruns <= snap.cycles
    assert 0.0 < snap.step_time_max < 1.0 and app.page_rate > 0.0
    print(f"\nloop with a browser connected: {int(snap.cycles)} cycles, {int(snap.late_cycles)} late, "
          f"{int(snap.overruns)} deadline overruns, step max {snap.step_time_max * 1e3:.2f} ms; "
          f"page {app.page_rate:.1f} Hz")


def test_a_second_page_watches_and_takes_over_when_the_first_closes(context, page, app):
    watcher = context.new_page()
    watcher.goto(f"http://127.0.0.1:{app.port}/")
    watcher.get_by_text("Watching", exact=False).first.wait_for(timeout=WAIT * 1e3)
    watcher.locator("text=/^#\\d /").first.wait_for(timeout=WAIT * 1e3)  # the state read-out
    assert watcher.get_by_role("button", name="Store pose", exact=True).count() == 0
    page.close()
    watcher.get_by_role("button", name="Store pose", exact=True).wait_for(timeout=WAIT * 1e3)
    watcher.get_by_role("cell", name="p1", exact=True).wait_for(timeout=WAIT * 1e3)  # the program stays
    assert context.foreign_requests == []  # offline: nothing but the pendant was asked for
