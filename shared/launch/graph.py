"""The graph as one object: compose.yaml's selected services as processes, plus a Zenoh session of the caller's
that watches their liveliness. `handmap up`, `handmap run`, the pipeline benchmark and the tests all use it."""

from __future__ import annotations

import os
import threading
from collections.abc import Callable, Mapping
from pathlib import Path

import zenoh

from shared.launch.compose import default_compose_file, load_compose, select
from shared.launch.supervisor import Supervisor
from shared.transport.config import settings_for
from shared.transport.keys import Keys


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
    ):
        self.compose_file = Path(compose_file or default_compose_file())
        self.env = {**os.environ, **(settings or {})}
        chosen = select(load_compose(self.compose_file, self.env), hands=hands, profiles=profiles, names=services)
        # The services that show or judge every hand (the metrics logger) learn which hands run.
        self.env.setdefault("HANDMAP_HANDS", ",".join(sorted({s.hand for s in chosen if s.hand})))
        specs = load_compose(self.compose_file, self.env)
        self.specs = select(specs, hands=hands, profiles=profiles, names=services)
        self.keys = Keys(self.env.get("HANDMAP_SESSION", "default"))
        self.supervisor = Supervisor(self.specs, self.env, cwd=self.compose_file.parent, output=output)
        self.startup_timeout = startup_timeout
        self.session: zenoh.Session | None = None
        self.alive: AliveWatch | None = None
        self.exit_codes: dict[str, int | None] = {}

    @property
    def hands(self) -> list[str]:
        return sorted({s.hand for s in self.specs if s.hand})

    def _open_session(self) -> None:
        router = next(s for s in self.specs if s.argv[:1] == ["router"])
        port = router.environment.get("HANDMAP_LISTEN", "").rsplit(":", 1)[-1]
        env = {"HANDMAP_CONNECT": f"tcp/127.0.0.1:{port}"}
        self.session = zenoh.open(settings_for("observer", environ={**self.env, **env}).build())
        self.alive = AliveWatch(self.session, self.keys)

    def _alive(self, name: str, timeout: float) -> bool:
        if self.session is None:
            self._open_session()
        return self.alive.wait(name, timeout)

    def __enter__(self) -> Graph:
        try:
            self.supervisor.start(alive=self._alive, timeout=self.startup_timeout)
            if self.session is None:
                self._open_session()
        except BaseException:
            self.close()
            raise
        return self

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
