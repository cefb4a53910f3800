"""The secured multi-host setup of deploy/secure, and the loopback-only default of the local one.

Two routers on loopback "hosts" (127.0.0.1 and 127.0.0.2) with TLS and client certificates on every link, made by
deploy/secure/make_certs.sh (the openssl CLI) into a temporary folder. The configs under test are the deploy/secure
files themselves; only their certificate paths are overridden (HANDMAP_ZENOH_SET), as on a host that keeps its
certificates somewhere other than /etc/handmap/certs. A denied put is dropped silently, so "denied" is asserted as
"never arrived, while the same sessions' allowed puts on the same links did".

Every process is started before this process opens a Zenoh session (the fixture does both, in that order), and
with fork+exec only (no preexec_fn).
"""

from __future__ import annotations

import contextlib
import ipaddress
import os
import shutil
import socket
import subprocess
import threading
import time
from collections.abc import Iterator
from dataclasses import dataclass, field
from functools import partial
from pathlib import Path

import psutil
import pytest
import zenoh

from shared.apps.launch.graph import AliveWatch
from shared.wire.messages import HandState, decode
from shared.wire.transport.config import DEFAULT_PEER_LISTEN, DEFAULT_ROUTER_ENDPOINT, ZenohSettings, settings_for
from shared.wire.transport.keys import Keys
from tests.support import Proc, free_port

ROOT = Path(__file__).resolve().parents[1]
SECURE = ROOT / "deploy" / "secure"
ROLES = ("source", "mapper", "sim", "recorder", "metrics", "operator")
# Transport settings of the caller's environment must not leak into the processes under test.
LEAKY_ENV = (
    "HANDMAP_ZENOH_MODE",
    "HANDMAP_CONNECT",
    "HANDMAP_LISTEN",
    "HANDMAP_ZENOH_CONFIG",
    "HANDMAP_ZENOH_SET",
    "HANDMAP_SESSION",
    "HANDMAP_SERVICE_NAME",
)


def second_host() -> str:
    """127.0.0.2 where it is a loopback address (Linux); elsewhere both "hosts" share 127.0.0.1 on two ports."""
    try:
        free_port("127.0.0.2")
    except OSError:
        return "127.0.0.1"
    return "127.0.0.2"


def cert_overrides(certs: Path, name: str, listen: bool = False) -> list[str]:
    """KEY:VALUE overrides pointing a deploy/secure config at `certs`: the CA and `name`'s certificate and key."""
    tls = "transport/link/tls"
    pairs = {
        "root_ca_certificate": "ca.pem",
        "connect_certificate": f"{name}.pem",
        "connect_private_key": f"{name}.key",
    }
    if listen:
        pairs |= {"listen_certificate": f"{name}.pem", "listen_private_key": f"{name}.key"}
    return [f"{tls}/{key}:{certs / file}" for key, file in pairs.items()]


def child_env(**extra: str) -> dict[str, str]:
    env = {k: v for k, v in os.environ.items() if k not in LEAKY_ENV}
    return {**env, "PYTHONUNBUFFERED": "1", **extra}


def is_loopback(address: str) -> bool:
    return ipaddress.ip_address(address.split("%")[0]).is_loopback


def listening(pid: int) -> list[tuple[str, str, int]]:
    """The sockets of a process that others could reach: TCP in LISTEN, and every bound UDP socket."""
    found = []
    for conn in psutil.Process(pid).net_connections(kind="inet"):
        if not conn.laddr:
            continue
        if conn.type == socket.SOCK_STREAM and conn.status == psutil.CONN_LISTEN:
            found.append(("tcp", conn.laddr.ip, conn.laddr.port))
        elif conn.type == socket.SOCK_DGRAM:
            found.append(("udp", conn.laddr.ip, conn.laddr.port))
    return found


# --- the default local setup ---------------------------------------------------------------------------------


@pytest.mark.graph
def test_default_local_setup_listens_on_loopback_only(tmp_path: Path) -> None:
    """The router and a peer service with handmap's defaults (the router on a free port instead of 7447, so that
    a running graph is left alone) hold no socket that another machine could reach: no 0.0.0.0, no multicast."""
    for role in ("router", "mapper"):
        for endpoint in settings_for(role, environ={}).listen:
            assert is_loopback(endpoint.split("/")[1].rsplit(":", 1)[0]), (role, endpoint)
    assert settings_for("router", environ={}).listen == [DEFAULT_ROUTER_ENDPOINT]
    assert settings_for("mapper", environ={}).listen == [DEFAULT_PEER_LISTEN]

    port = free_port("127.0.0.1")
    endpoint = DEFAULT_ROUTER_ENDPOINT.rsplit(":", 1)[0] + f":{port}"
    env = child_env(HANDMAP_SESSION=f"lo{os.getpid()}")
    procs = [Proc("router", ["services.router", "--listen", endpoint], env)]
    try:
        procs[0].wait_ready()
        procs.append(Proc("mapper", ["services.mapper", "--hand", "allegro", "--connect", endpoint], env))
        procs[1].wait_ready()
        for proc in procs:
            sockets = listening(proc.popen.pid)
            assert any(kind == "tcp" for kind, _, _ in sockets), f"{proc.name} listens on nothing: {sockets}"
            exposed = [s for s in sockets if not is_loopback(s[1])]
            assert not exposed, f"{proc.name} listens beyond loopback: {exposed}"
        assert ("tcp", "127.0.0.1", port) in listening(procs[0].popen.pid)
    finally:
        codes = {p.name: p.stop() for p in reversed(procs)}
    assert codes == dict.fromkeys(codes, 0), codes


# --- the secured graph ---------------------------------------------------------------------------------------


@dataclass
class Secured:
    certs: Path
    rogue: Path  # a second CA, with its own CN=mapper certificate
    a: str  # router endpoints: the first "host", the second
    b: str
    session: str  # the services' session; the probes use their own
    procs: dict[str, Proc] = field(default_factory=dict)

    def settings(self, identity: str, endpoint: str, certs: Path | None = None) -> ZenohSettings:
        """A client session of `identity` with its deploy/secure config, as a service of that role opens it."""
        overrides = cert_overrides(self.certs, identity)
        if certs is not None:  # someone else's certificate, the CA still ours
            overrides = [*overrides[:1], *cert_overrides(certs, identity)[1:]]
        return ZenohSettings(
            mode="client", connect=[endpoint], config_file=str(SECURE / f"{identity}.json5"), overrides=overrides
        )

    def open(self, identity: str, endpoint: str) -> zenoh.Session:
        return zenoh.open(self.settings(identity, endpoint).build())


def make_certs(out: Path, *routers: str, clients: str | None = None) -> None:
    env = {**os.environ, **({"CLIENTS": clients} if clients else {})}
    done = subprocess.run(
        ["bash", str(SECURE / "make_certs.sh"), str(out), *routers], env=env, capture_output=True, text=True
    )
    assert done.returncode == 0, done.stderr


@pytest.fixture(scope="module")
def secured(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Secured]:
    """Routers on two loopback hosts, then the services of one hand as clients with their roles' certificates:
    source and recorder on the first host, mapper, simulator and metrics logger on the second."""
    if shutil.which("openssl") is None:
        pytest.skip("openssl not found: the test certificates are made with the openssl CLI")
    tmp = tmp_path_factory.mktemp("secure")
    host_b = second_host()
    make_certs(tmp / "certs", "router-a=DNS:localhost,IP:127.0.0.1", f"router-b=DNS:localhost,IP:{host_b}")
    make_certs(tmp / "rogue", clients="mapper")
    port_a, port_b = free_port("127.0.0.1"), free_port(host_b)
    a, b = f"tls/127.0.0.1:{port_a}", f"tls/{host_b}:{port_b}"
    graph = Secured(tmp / "certs", tmp / "rogue", a, b, session=f"sec{os.getpid()}")
    common = {"HANDMAP_SESSION": graph.session}

    def start(name: str, argv: list[str], **env: str) -> Proc:
        graph.procs[name] = Proc(name, argv, child_env(**common, HANDMAP_SERVICE_NAME=name, **env))
        return graph.procs[name]

    def router(name: str, listen: str, *connect: str) -> Proc:
        overrides = ";".join(cert_overrides(graph.certs, name, listen=True))
        argv = ["services.router", "--listen", listen, *(f"--connect={c}" for c in connect)]
        return start(name, argv, HANDMAP_ZENOH_CONFIG=str(SECURE / "router.json5"), HANDMAP_ZENOH_SET=overrides)

    def service(role: str, name: str, argv: list[str], endpoint: str) -> None:
        overrides = ";".join(cert_overrides(graph.certs, role))
        env = {"HANDMAP_ZENOH_CONFIG": str(SECURE / f"{role}.json5"), "HANDMAP_ZENOH_SET": overrides}
        start(name, argv, HANDMAP_ZENOH_MODE="client", HANDMAP_CONNECT=endpoint, **env)

    try:
        router("router-a", graph.a).wait_ready()
        router("router-b", graph.b, graph.a).wait_ready()
        service("source", "source", ["services.source", "--rate", "100"], graph.a)
        service("recorder", "recorder", ["services.recorder", "--out", str(tmp / "rec")], graph.a)
        service("mapper", "mapper-allegro", ["services.mapper", "--hand", "allegro", "--mode", "joint"], graph.b)
        service("sim", "sim-allegro", ["services.sim", "--hand", "allegro"], graph.b)
        service("metrics", "metrics", ["services.metrics", "--no-viewer", "--out", str(tmp / "met")], graph.b)
        for proc in graph.procs.values():
            proc.wait_ready()
        yield graph
    finally:
        codes = {name: graph.procs[name].stop() for name in reversed(graph.procs)}
    failed = {name: "\n".join(graph.procs[name].lines[-10:]) for name, code in codes.items() if code != 0}
    assert not failed, f"exit codes {codes}:\n" + "\n".join(f"--- {n}\n{out}" for n, out in failed.items())


def test_every_deploy_config_loads() -> None:
    for path in sorted(SECURE.glob("*.json5")):
        config = ZenohSettings(mode="router" if path.stem == "router" else "client", config_file=str(path)).build()
        assert config.get_json("transport/link/protocols") == '["tls"]', path.name
        assert config.get_json("transport/link/tls/enable_mtls") == "true", path.name
    assert {p.stem for p in SECURE.glob("*.json5")} == {"router", *ROLES}


@pytest.mark.graph
def test_sessions_without_the_right_certificate_are_refused(secured: Secured) -> None:
    """Refused at connection: zenoh.open fails (a client gives up when its router will not have it), so such a
    session can neither put nor receive anything."""
    trusts_ca = cert_overrides(secured.certs, "any")[:1]  # it trusts the routers, but has no certificate to show
    attempts = [("plain TCP to a TLS port", ZenohSettings(mode="client", connect=[secured.a.replace("tls/", "tcp/")]))]
    for endpoint in (secured.a, secured.b):
        attempts += [
            ("no client certificate", ZenohSettings(mode="client", connect=[endpoint], overrides=trusts_ca)),
            ("CN=mapper from another CA", secured.settings("mapper", endpoint, certs=secured.rogue)),
        ]
    for why, settings in attempts:
        try:
            zenoh.open(settings.build()).close()
        except zenoh.ZError as exc:
            assert "Unable to connect" in str(exc), (why, exc)
        else:
            pytest.fail(f"{why}: a session to {settings.connect} was opened")


@pytest.mark.graph
def test_role_configs_refuse_peer_mode(secured: Secured) -> None:
    """Left in the default peer mode (which would link peers directly, past the router's rules), a role's session
    fails to open: peers listen, on tcp by default (not allowed), and the role configs hold no listen certificate."""
    env = {
        "HANDMAP_ZENOH_CONFIG": str(SECURE / "mapper.json5"),
        "HANDMAP_ZENOH_SET": ";".join(cert_overrides(secured.certs, "mapper")),
        "HANDMAP_CONNECT": secured.b,
    }
    for listen, why in (({}, "Unsupported protocol: tcp"), ({"HANDMAP_LISTEN": "tls/127.0.0.1:0"}, "Missing TLS")):
        settings = settings_for("mapper", environ={**env, **listen})
        assert settings.mode == "peer"
        with pytest.raises(zenoh.ZError, match=why):
            zenoh.open(settings.build()).close()


@pytest.mark.graph
def test_each_identity_may_put_only_its_own_keys(secured: Secured) -> None:
    """Puts by certificate name, across both routers: every allowed put reaches watchers on both hosts, every put
    on another role's keys reaches neither (and so for liveliness tokens)."""
    keys = Keys(f"probe{os.getpid()}")
    allowed = [  # (identity, router, key)
        ("source", "a", keys.ph_joints),
        ("source", "b", keys.ph_joints),
        ("mapper", "b", keys.command("allegro")),
        ("mapper", "b", keys.mapping("allegro")),
        ("mapper", "b", keys.status("mapper-allegro")),
        ("sim", "a", keys.state("allegro")),
        ("sim", "a", keys.tf("allegro")),
        ("operator", "a", keys.control),
        ("recorder", "a", keys.status("recorder")),
    ]
    denied = [
        ("source", "a", keys.command("allegro")),  # dropped by the first router
        ("source", "b", keys.command("allegro")),  # and by the second
        ("source", "a", keys.control),
        ("source", "a", keys.status("mapper-allegro")),
        ("mapper", "b", keys.ph_joints),
        ("mapper", "b", keys.state("allegro")),
        ("mapper", "b", keys.status("source")),
        ("sim", "a", keys.command("allegro")),
        ("recorder", "a", keys.ph_joints),
        ("recorder", "a", keys.command("allegro")),
        ("metrics", "b", keys.command("allegro")),
        ("operator", "a", keys.command("allegro")),
    ]
    tokens_allowed = [("mapper", "b", keys.alive("mapper-allegro")), ("source", "a", keys.alive("source"))]
    tokens_denied = [("source", "a", keys.alive("mapper-fake")), ("sim", "a", keys.alive("source-fake"))]
    endpoints = {"a": secured.a, "b": secured.b}
    senders = {(who, at) for who, at, _ in allowed + denied + tokens_allowed + tokens_denied}
    got: dict[str, set[tuple[str, bytes]]] = {"a": set(), "b": set()}
    alive: dict[str, set[str]] = {"a": set(), "b": set()}

    with contextlib.ExitStack() as stack:
        watchers = {"a": stack.enter_context(secured.open("recorder", secured.a))}
        watchers["b"] = stack.enter_context(secured.open("metrics", secured.b))
        subs = []
        for at, session in watchers.items():
            on_put = partial(lambda at, s: got[at].add((str(s.key_expr), s.payload.to_bytes())), at)
            on_token = partial(lambda at, s: alive[at].add(str(s.key_expr)), at)
            subs.append(session.declare_subscriber(keys.everything, on_put))
            subs.append(session.liveliness().declare_subscriber(keys.alive_all, on_token))
        sessions = {(who, at): stack.enter_context(secured.open(who, endpoints[at])) for who, at in sorted(senders)}
        tokens = [sessions[who, at].liveliness().declare_token(key) for who, at, key in tokens_allowed + tokens_denied]

        def put_all() -> None:
            for who, at, key in allowed + denied:
                sessions[who, at].put(key, f"{who}@{at}".encode())

        expected = {(key, f"{who}@{at}".encode()) for who, at, key in allowed}
        expected_alive = {key for _, _, key in tokens_allowed}
        deadline = time.monotonic() + 15
        while not all(expected <= got[w] and expected_alive <= alive[w] for w in got):
            assert time.monotonic() < deadline, {w: (expected - got[w], expected_alive - alive[w]) for w in got}
            put_all()
            time.sleep(0.05)
        for _ in range(10):  # a further half second: whatever was let through has had the time to arrive
            put_all()
            time.sleep(0.05)
        for token in tokens:
            token.undeclare()
        for sub in subs:
            sub.undeclare()

    forbidden = {(key, f"{who}@{at}".encode()) for who, at, key in denied}
    for w in got:
        assert not got[w] & forbidden, f"watcher on {w} received denied puts: {sorted(got[w] & forbidden)}"
        assert not alive[w] & {key for _, _, key in tokens_denied}, f"watcher on {w}: {sorted(alive[w])}"


@pytest.mark.graph
def test_secured_graph_runs_end_to_end(secured: Secured) -> None:
    """The real services under their roles' certificates, as clients of two routers: commands mapped on the
    second host drive the simulator there and its state reaches the first; every service's status gets through."""
    keys = Keys(secured.session)
    services = ["router-a", "router-b", "source", "recorder", "mapper-allegro", "sim-allegro", "metrics"]
    states: list[HandState] = []
    statuses: set[str] = set()
    commanded = threading.Event()

    def on_state(sample: zenoh.Sample) -> None:
        state = decode(sample.payload.to_bytes(), HandState)
        if state.receipts:
            states.append(state)
            commanded.set()

    with secured.open("operator", secured.a) as session:
        watch = AliveWatch(session, keys)
        subs = [
            session.declare_subscriber(keys.state("allegro"), on_state),
            session.declare_subscriber(keys.status_all, lambda s: statuses.add(str(s.key_expr).rsplit("/", 1)[-1])),
        ]
        try:
            for name in services:
                assert watch.wait(name, 15), f"no liveliness token of {name}; alive: {sorted(watch.alive)}"
            assert commanded.wait(20), "no simulator state with command receipts reached the first host"
            deadline = time.monotonic() + 5
            while not set(services) <= statuses and time.monotonic() < deadline:
                time.sleep(0.05)
            assert set(services) <= statuses, f"status of {sorted(set(services) - statuses)} never arrived"
            receipt = states[-1].receipts[-1]
            assert receipt.lineage.source_seq > 0
        finally:
            for sub in subs:
                sub.undeclare()
            watch.undeclare()
