"""Shared fixtures: the hand folders every parametrized hand test runs over."""

from __future__ import annotations

from pathlib import Path

import pytest

from shared.models.hands import builtin_hands_dir

HAND_FOLDERS = sorted(p for p in builtin_hands_dir().iterdir() if (p / "hand.toml").is_file())


@pytest.fixture(params=HAND_FOLDERS, ids=[p.name for p in HAND_FOLDERS])
def hand_folder(request: pytest.FixtureRequest) -> Path:
    return request.param


@pytest.fixture(autouse=True, scope="session")
def _private_cache(tmp_path_factory: pytest.TempPathFactory) -> None:
    """Workspace caches go to a fresh folder: tests start cold and never touch the user's cache."""
    import os

    os.environ["HANDMAP_CACHE_DIR"] = str(tmp_path_factory.mktemp("handmap-cache"))


@pytest.fixture(autouse=True, scope="session")
def _compiled_kernels() -> None:
    """The per-frame kernels compiled before the first test (once after a checkout: 30-60 s), so that the
    services a test starts load them instead of compiling them side by side."""
    from shared.apps import compiled

    compiled.prepare(fitting=True)


GLOVE_HAND = "allegro"
GLOVE_SERVICES = ["router", f"mapper-{GLOVE_HAND}", f"sim-{GLOVE_HAND}", "recorder", "metrics"]


@pytest.fixture(scope="module")
def glove_graph(tmp_path_factory: pytest.TempPathFactory):
    """A graph without a source, in joint mode: the test process plays the glove, so each frame it publishes is
    the only input. One per test module that asks for it, stopped when the module is done (every service must
    then exit with code 0)."""
    from shared.apps.launch.graph import Graph
    from shared.models.hands import load_hand
    from shared.wire.messages import HandState, JointCommand, ServiceStatus
    from shared.wire.transport.channels import Outlet
    from tests.support import Inbox, Lines, glove_frame, glove_publish, graph_settings, until

    lines = Lines()
    out = tmp_path_factory.mktemp("glove")
    settings = graph_settings("glove", HANDMAP_MODE="joint", HANDMAP_OUT_DIR=str(out))
    g = Graph(services=GLOVE_SERVICES, settings=settings, output=lines)
    g.lines, g.out, g.hand = lines, out, GLOVE_HAND
    with g:
        g.commands, g.states, g.status = Inbox(JointCommand), Inbox(HandState), Inbox(ServiceStatus)
        subs = [
            g.session.declare_subscriber(g.keys.command(GLOVE_HAND), g.commands),
            g.session.declare_subscriber(g.keys.state(GLOVE_HAND), g.states),
            g.session.declare_subscriber(g.keys.status_all, g.status),
        ]
        g.glove = Outlet(g.session, g.keys.ph_joints, "glove", latest_value=False)
        g.primary = load_hand("paradigmatic")
        # Every service's token is up, and yet frames published at once can be lost: seen twice in ~60 starts, a
        # burst of frames right after the start of which the last was never mapped, nothing rejected (our reading:
        # the peers' direct links still forming, the router's brokering of the first frames ending meanwhile). So
        # a frame is re-sent until one is mapped end to end, and the tests start on a working path.
        sent: set[int] = set()

        def send_open_hand() -> None:
            sent.add(glove_publish(g, glove_frame(g)))
            g.commands.wait_for(lambda c: c.lineage.source_stamp_ns in sent, timeout=0.2)

        assert until(lambda: any(c.lineage.source_stamp_ns in sent for c in g.commands.snapshot()), send_open_hand)
        g.warm_up = sent  # the stamps of those frames
        yield g
        for sub in subs:
            sub.undeclare()
        codes = g.close()
    assert codes == dict.fromkeys(codes, 0), (codes, lines.tail(30))
