"""The ros2 service SIGKILLed in a running graph: its warm standby (compose's `x-handmap-standby`) takes the
service and the commands reach the ROS side again. The gap (the kill to the first command a ROS 2
subscriber in another process receives from the new process) is printed (`pytest -s`), never asserted: this
test only waits, up to `GIVE_UP_S`, for the commands to flow again."""

from __future__ import annotations

import os
import signal
import threading
import time

import pytest

from shared.apps.launch.graph import Graph
from shared.models.hands import load_hand
from shared.runtime.standby import standby_name
from shared.wire.transport.channels import Outlet
from tests.support import GIVE_UP_S, ROOT, Lines, glove_frame, graph_settings, wait_replaced
from tests.test_ros2_graph import Listener, ros_environment

pytestmark = pytest.mark.graph

GLOVE_PERIOD_S = 0.005  # [s] the test's PH frames: 200 Hz, as a glove


def test_a_killed_ros2_service_is_restarted_and_commands_reach_ros_again(tmp_path) -> None:
    ros_env = ros_environment(21)
    topic = "/handmap/allegro/joint_command"
    listener = Listener([f"joint_state:{topic}"], {**os.environ, **ros_env, "PYTHONPATH": str(ROOT)})
    settings = graph_settings(
        "ros2restart",
        HANDMAP_MODE="joint",
        HANDMAP_OUT_DIR=str(tmp_path),
        HANDMAP_HANDS="allegro",
        HANDMAP_ROS2_TF="off",
        HANDMAP_ROS2_WAIT_SUBSCRIBERS=str(GIVE_UP_S),  # each process waits for the listener before it is ready
        **ros_env,
    )
    lines = Lines()
    stop = threading.Event()
    try:
        with Graph(services=["router", "mapper-allegro", "ros2"], settings=settings, output=lines) as g:
            g.lines = lines  # for wait_replaced, as the graph fixtures do
            g.primary = load_hand("paradigmatic")
            glove = Outlet(g.session, g.keys.ph_joints, "glove", latest_value=False)

            def play() -> None:  # frames all along, as a glove would: the mapper maps them, the service forwards
                while not stop.wait(GLOVE_PERIOD_S):
                    glove.put(glove_frame(g))

            player = threading.Thread(target=play, daemon=True)
            player.start()
            assert listener.wait_count(topic, 1), lines.tail(15)
            # The launcher's warm standby (compose's x-handmap-standby), its publishers matched while idle.
            assert g.alive.wait(standby_name("ros2"), GIVE_UP_S), lines.tail(15)
            standby = g.supervisor.standby_pid("ros2")
            pid = g.supervisor.pid("ros2")
            killed_ns, killed, mark = time.time_ns(), time.monotonic(), len(lines)
            os.kill(pid, signal.SIGKILL)
            # The standby's token can be up before the router has dropped the dead one's, leaving no moment
            # without one: the launcher's line says the standby took over.
            assert wait_replaced(g, "ros2", mark), lines.tail(15)
            assert g.alive.wait("ros2", GIVE_UP_S), lines.tail(15)
            back = time.monotonic() - killed
            assert g.supervisor.pid("ros2") == standby != pid  # the standby took the service: no cold start

            def after_kill() -> list[dict]:  # commands of PH frames taken after the kill: the new process's
                return [m for m in listener.messages(topic) if m["stamp_ns"] > killed_ns]

            with listener.cond:
                assert listener.cond.wait_for(after_kill, GIVE_UP_S), lines.tail(15)
            first = min(m["received_ns"] for m in after_kill())
            print(
                f"ros2 service back (liveliness) after {back:.2f} s; commands on ROS again after "
                f"{(first - killed_ns) / 1e9:.2f} s"
            )
            stop.set()
            player.join(5)
    finally:
        stop.set()
        assert listener.stop() == 0
