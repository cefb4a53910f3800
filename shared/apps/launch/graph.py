"""The graph as one object: compose.yaml's selected services as processes, plus a Zenoh session of the caller's
that watches their liveliness. `handmap up`, `handmap run`, the pipeline benchmark and the tests all use it."""

from __future__ import annotations

import os
import socket
import threading
from collections.abc import Callable, Mapping
from pathlib import Path

import zenoh

from shared.apps import compiled
from shared.apps.launch.compose import ComposeError, default_compose_file, hand_location, load_compose, select
from shared.apps.launch.supervisor import Supervisor, router_endpoint
from shared.core.errors import HandmapError
from shared.wire.transport.config import settings_for
from shared.wire.transport.keys import Keys


class AliveWatch:
    """Which services of a session hold a liveliness token, kept current by a liveliness subscriber."""

    def __init__(self, session: zenoh.Session, keys: Keys):
        self.alive: set[str] = set()
        self._cond = threading.Condition()
        prefix = keys.alive("x")[:-1]

        def on_token(sample: zenoh.Sample) -> None:
            name = str(sample.key_expr).removeprefix(prefix)
            with self._cond:
                if sample.kind == zenoh.SampleKind.PUT:
                    self.alive.add(name)
                else:
                    self.alive.discard(name)
                self._cond.notify_all()

        self._sub = session.liveliness().declare_subscriber(keys.alive_all, on_token, history=True)

    def wait(self, name: str, timeout: float, present: bool = True) -> bool:
        with self._cond:
            return self._cond.wait_for(lambda: (name in self.alive) == present, timeout)

    def undeclare(self) -> None:
        self._sub.undeclare()


LIVE_QUERY_S = 2.0  # [s] how long to ask a running router for its session's liveliness tokens


def port_in_use(host: str, port: int) -> bool:
    with socket.socket() as sock:
        try:
            sock.bind((host, port))
        except OSError:
            return True
    return False


def live_services(endpoint: str, keys: Keys, env: Mapping[str, str]) -> set[str]:
    """The services holding liveliness tokens in `keys`' session, as seen through the router at `endpoint`."""
    prefix = keys.alive("x")[:-1]
    # A client's query is answered by the router at once; a fresh peer's, only once its routes are known.
    env = {**env, "HANDMAP_CONNECT": endpoint, "HANDMAP_ZENOH_MODE": "client"}
    try:
        with zenoh.open(settings_for("observer", environ=env).build()) as session:
            replies = session.liveliness().get(keys.alive_all, timeout=LIVE_QUERY_S)
            return {str(r.ok.key_expr).removeprefix(prefix) for r in replies if r.ok is not None}
    except zenoh.ZError:  # not a Zenoh router, or not one that lets us in
        return set()


class Graph:
    """Context manager: on enter the selected services run and have announced themselves; on exit they stop."""

    def __init__(
        self,
        *,
        compose_file: Path | None = None,
        hands: list[str] | None = None,
        profiles: list[str] | None = None,
        services: list[str] | None = None,
        settings: Mapping[str, str] | None = None,
        output: Callable[[str, str], None] | None = None,
        startup_timeout: float = 90.0,
        without: list[str] | None = None,
    ):
        """`without`: services of the selection to leave out (a hand's simulator whose place a robot takes);
        nothing chosen may depend on them."""
        self.compose_file = Path(compose_file or default_compose_file())
        self.env = {**os.environ, **(settings or {})}
        # Hands by name stay names; hands by path become absolute folders, which the services (run in the compose
        # file's folder) can load; a hand without concrete services gets the compose file's template.
        hands = None if hands is None else list(dict.fromkeys(hand_location(h) for h in hands))
        loaded = load_compose(self.compose_file, self.env, hands=hands)
        chosen = select(loaded, hands=hands, profiles=profiles, names=services)
        # The services that show or judge every hand (the metrics logger) learn which hands run.
        self.env.setdefault("HANDMAP_HANDS", ",".join(sorted({s.hand for s in chosen if s.hand})))
        specs = load_compose(self.compose_file, self.env, hands=hands)
        left_out = set(without or [])
        chosen = select(specs, hands=hands, profiles=profiles, names=services)
        self.specs = [s for s in chosen if s.name not in left_out]
        needed = sorted({d for s in self.specs for d in s.depends_on} & left_out)
        if needed:
            raise ComposeError(f"services {needed} are left out, but others depend on them")
        self.keys = Keys(self.env.get("HANDMAP_SESSION", "default"))
        self.supervisor = Supervisor(self.specs, self.env, cwd=self.compose_file.parent, output=output)
        self.startup_timeout = startup_timeout
        self.session: zenoh.Session | None = None
        self.alive: AliveWatch | None = None
        self.exit_codes: dict[str, int | None] = {}

    @property
    def hands(self) -> list[str]:
        return sorted({s.hand for s in self.specs if s.hand})

    @property
    def router_address(self) -> str:
        """The router's endpoint as a process on this machine connects to it (`tcp/127.0.0.1:PORT`): where an
        outside tracker publishes."""
        router = next(s for s in self.specs if s.argv[:1] == ["router"])
        port = router.environment.get("HANDMAP_LISTEN", "").rsplit(":", 1)[-1]
        return f"tcp/127.0.0.1:{port}"

    def _open_session(self) -> None:
        env = {"HANDMAP_CONNECT": self.router_address}
        self.session = zenoh.open(settings_for("observer", environ={**self.env, **env}).build())
        self.alive = AliveWatch(self.session, self.keys)

    def _alive(self, name: str, timeout: float) -> bool:
        if self.session is None:
            self._open_session()
        assert self.alive is not None  # (made with the session)
        return self.alive.wait(name, timeout)

    def _refuse_a_taken_port(self) -> None:
        """A second graph on a router port in use would join the first one's routing (its services, on the same
        session, would drive the first graph's hands): refuse, naming the live services found there."""
        router = next((s for s in self.specs if s.argv[:1] == ["router"]), None)
        endpoint = None if router is None else router_endpoint(router.environment)
        if endpoint is None:
            return
        host = endpoint[0] if endpoint[0] not in ("0.0.0.0", "") else "127.0.0.1"
        if not port_in_use(host, endpoint[1]):
            return
        live = live_services(f"tcp/{host}:{endpoint[1]}", self.keys, self.env)
        where = f"router port {endpoint[1]} is in use"
        if live:
            where += f" by a graph whose session {self.keys.session!r} has live services ({', '.join(sorted(live))})"
        raise HandmapError(
            f"{where}: another graph is running. Stop it, or start this one beside it with its own "
            "--router-port N (and --session NAME)"
        )

    def __enter__(self) -> Graph:
        try:
            self._refuse_a_taken_port()
            if any(spec.argv[:1] == ["mapper"] for spec in self.specs):  # one compile, not one per mapper
                took = compiled.prepare(fitting=self._fits_keypoints())
                if took is not None:
                    self.supervisor.output("handmap", f"compiled the per-frame kernels in {took:.0f} s (once)")
            self.supervisor.start(alive=self._alive, timeout=self.startup_timeout)
            if self.session is None:
                self._open_session()
        except BaseException:
            self.close()
            raise
        return self

    def _fits_keypoints(self) -> bool:
        """Whether the graph's source fits a person's keypoints (`HANDMAP_INPUT`), rather than playing the
        glove emulator or a recording."""
        return bool(self.env.get("HANDMAP_INPUT")) and any(spec.argv[:1] == ["source"] for spec in self.specs)

    def close(self) -> dict[str, int | None]:
        """Stop the services (SIGTERM, then SIGKILL after a grace period); their exit codes. Idempotent."""
        if self.exit_codes:
            return self.exit_codes
        self.exit_codes = self.supervisor.stop()
        if self.alive is not None:
            self.alive.undeclare()
            self.alive = None
        if self.session is not None:
            self.session.close()
            self.session = None
        return self.exit_codes

    def __exit__(self, *exc: object) -> None:
        self.close()
