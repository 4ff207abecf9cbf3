"""The controlling page's handle without a browser: what the scene is sent per update.

After a drag the browser's transform controls kept the page's on-demand renderer busy
(software WebGL: screenshots took 9-43 s and a hover 47-52 s, tests/test_pendant_app.py with
the convex link geometry); a released handle is therefore replaced by a new scene node once,
and at rest an update sends the handle nothing.
"""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest

pytest.importorskip("viser")

from leadthrough.pendant.controls import Controls  # noqa: E402
from leadthrough.pendant.shared import MODE_GUIDING, MODE_REPLAY  # noqa: E402


class FakeHandle:
    """A scene or GUI handle that records every attribute the pendant writes."""

    def __init__(self, log: list, name: str):
        object.__setattr__(self, "_log", log)
        object.__setattr__(self, "name", name)
        object.__setattr__(self, "removed", False)
        object.__setattr__(self, "visible", True)
        object.__setattr__(self, "position", np.zeros(3))
        object.__setattr__(self, "wxyz", (1.0, 0.0, 0.0, 0.0))

    def __setattr__(self, key, value):
        self._log.append((self.name, key))
        object.__setattr__(self, key, value)

    def remove(self):
        self._log.append((self.name, "remove"))
        object.__setattr__(self, "removed", True)

    def on_update(self, callback):
        return callback

    on_click = on_hold = lambda self, *a, **k: (lambda f: f)  # noqa: E731


class FakeClient:
    def __init__(self):
        self.log: list = []
        self.nodes: list[FakeHandle] = []
        self.gui = SimpleNamespace(add_button=self._gui, add_checkbox=self._gui)
        self.scene = SimpleNamespace(add_transform_controls=self._transform_controls)

    def _gui(self, label, **_):
        return FakeHandle(self.log, f"gui:{label}")

    def _transform_controls(self, name, position=(0.0, 0.0, 0.0), visible=True, **_):
        assert all(n.name != name or n.removed for n in self.nodes), f"{name} is still in the scene"
        node = FakeHandle(self.log, name)
        object.__setattr__(node, "position", np.asarray(position, dtype=float))
        object.__setattr__(node, "visible", visible)
        self.nodes.append(node)
        self.log.append((name, "add"))
        return node


def snap(p, mode=MODE_GUIDING):
    return SimpleNamespace(mode=mode, tcp_position=np.asarray(p, dtype=float))


def handle_messages(client: FakeClient, start: int) -> list:
    return [m for m in client.log[start:] if not m[0].startswith("gui:")]


@pytest.fixture
def controls():
    client = FakeClient()
    app = SimpleNamespace(orientation=False, shells_shown=False)
    return client, Controls(client, app, pushes=True)


def test_at_rest_an_update_sends_the_handle_nothing(controls):
    client, c = controls
    p = np.array([0.3, 0.0, 0.5])
    c.update(snap(p), grabbed=False)
    assert np.allclose(c.handle.position, p)
    start = len(client.log)
    for _ in range(50):  # 2 s of page refreshes with the arm at rest (noise below SNAP_DISTANCE)
        c.update(snap(p + 1e-5), grabbed=False)
    assert handle_messages(client, start) == []


def test_a_released_drag_replaces_the_handle_node_once_at_the_tcp(controls):
    client, c = controls
    p = np.array([0.3, 0.0, 0.5])
    c.update(snap(p), grabbed=False)
    first = c.handle
    c.update(snap(p + [0.01, 0, 0]), grabbed=True)  # dragged: the page moves it, not the server
    assert [m for m in handle_messages(client, 0) if m[1] in ("add", "remove")] == [(first.name, "add")]
    c.release_handle()  # the drag's end (PendantApp.handle_moved, phase "end")
    start = len(client.log)
    tcp = p + [0.03, 0, 0]
    c.update(snap(tcp), grabbed=False)
    second = c.handle
    assert first.removed and not second.removed and second.name != first.name
    assert np.allclose(second.position, tcp) and second.visible
    # made at the TCP, shown: no message moves it or shows it after it was added
    assert handle_messages(client, start) == [(first.name, "remove"), (second.name, "add")]
    start = len(client.log)
    for _ in range(25):  # once: the following updates at rest send nothing
        c.update(snap(tcp), grabbed=False)
    assert handle_messages(client, start) == [] and c.handle is second


def test_a_handle_renewed_during_a_replay_stays_hidden(controls):
    client, c = controls
    c.update(snap([0.3, 0.0, 0.5]), grabbed=False)
    c.release_handle()
    start = len(client.log)
    c.update(snap([0.3, 0.0, 0.5], mode=MODE_REPLAY), grabbed=False)
    assert c.handle.visible is False and len(client.nodes) == 2
    assert [m for m in handle_messages(client, start) if m[0] == c.handle.name] == [(c.handle.name, "add")]
