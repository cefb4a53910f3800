"""One graph per session and port: a second graph is refused before it starts anything, bad options are refused
before anything starts, and a service that fails while starting ends the start at once, not restarted."""

from __future__ import annotations

import pytest

from shared.apps.launch.graph import Graph
from shared.core.errors import HandmapError
from tests.support import Lines, graph_settings, handmap

pytestmark = pytest.mark.graph


def test_a_second_graph_on_a_taken_port_is_refused_naming_the_live_services() -> None:
    settings = graph_settings("twice")
    with Graph(services=["router", "mapper-allegro"], settings=settings, output=Lines()) as first:
        run = handmap("up", "router", "mapper-allegro", env=settings)
        assert run.returncode == 2, run.stdout + run.stderr
        assert f"router port {settings['HANDMAP_ROUTER_PORT']} is in use" in run.stderr
        assert "mapper-allegro" in run.stderr and "--router-port" in run.stderr and "--session" in run.stderr
        assert "running" not in run.stdout  # nothing of the second graph started
        assert first.supervisor.running() == {"router": True, "mapper-allegro": True}


def test_a_service_that_fails_while_starting_ends_the_start_with_its_last_lines() -> None:
    lines = Lines()
    settings = graph_settings("badmode", HANDMAP_MODE="sideways")
    graph = Graph(services=["router", "mapper-allegro"], settings=settings, output=lines)
    with pytest.raises(HandmapError, match=r"mapper-allegro exited with code 2 while starting:[\s\S]*sideways"):
        graph.__enter__()
    assert not any("restarting" in line for line in lines), lines.tail()


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["up", "--mode", "workspce"], "--mode 'workspce'"),
        (["up", "--scenario", "juggle"], "--scenario 'juggle'"),
        (["up", "--rate", "0"], "--rate 0"),
        (["up", "--hand", "nosuch"], "unknown hand 'nosuch'"),
    ],
)
def test_up_checks_its_options_before_anything_starts(args: list[str], message: str) -> None:
    run = handmap(*args)
    assert run.returncode == 2 and message in run.stderr, run.stderr
    assert "running" not in run.stdout and "|" not in run.stdout  # no service printed a line


def test_run_takes_session_and_port_from_the_environment_as_its_help_says() -> None:
    help_text = handmap("run", "--help").stdout
    assert "[env HANDMAP_SESSION, else run]" in help_text
    assert "HANDMAP_ROUTER_PORT, else a free port]" in " ".join(help_text.split())
    up_help = " ".join(handmap("up", "--help").stdout.split())
    assert "[env HANDMAP_SESSION, else default]" in up_help and "HANDMAP_ROUTER_PORT, else 7447]" in up_help


def test_up_writes_one_session_into_one_folder(tmp_path) -> None:
    import os
    import subprocess
    import sys

    env = {**os.environ, **graph_settings("onefolder")}
    env.pop("HANDMAP_OUT_DIR", None)
    run = subprocess.run(
        [sys.executable, "-m", "shared.apps.cli.main", "up", "--seconds", "3"],
        cwd=tmp_path,
        env=env,
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert run.returncode == 0, run.stdout[-2000:] + run.stderr
    folders = list((tmp_path / "recordings").iterdir())
    assert len(folders) == 1, folders
    assert {"session.mcap", "session.rrd", "summary.json"} <= {p.name for p in folders[0].iterdir()}
    assert f"recording to {folders[0]}" in run.stdout
