"""The one place a Zenoh configuration is built, for every service, the launcher, the benchmarks and the tests.

A Zenoh config file (TLS, access control, tuning) is the base; on top of it handmap always sets the topology —
mode, connect and listen endpoints, each from the command line, else the `HANDMAP_*` environment variable, else
the role's default — so a file's own `mode`/`connect`/`listen` are replaced: give those as options or variables.
`KEY:VALUE` overrides (Zenoh config paths, JSON5 values) are applied last, environment first. Defaults keep
everything on loopback with multicast scouting off, so nothing listens beyond this machine and parallel runs
never find each other by accident.

    HANDMAP_ZENOH_MODE    peer | client | router         --zenoh-mode
    HANDMAP_CONNECT       comma-separated endpoints       --connect
    HANDMAP_LISTEN        comma-separated endpoints       --listen
    HANDMAP_ZENOH_CONFIG  path of a JSON5 config file     --zenoh-config
    HANDMAP_ZENOH_SET     ';'-separated KEY:VALUE         --zenoh-set KEY:VALUE (repeatable)
"""

from __future__ import annotations

import argparse
import json
import os
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path

import zenoh

from shared.core.errors import ParameterError

DEFAULT_ROUTER_ENDPOINT = "tcp/127.0.0.1:7447"
# Peers listen on an ephemeral loopback port: the router gossips it to the other peers, which then connect
# directly, so data takes one hop, not two.
DEFAULT_PEER_LISTEN = "tcp/127.0.0.1:0"
MODES = ("peer", "client", "router")


RECONNECT = {"period_init_ms": 100, "period_max_ms": 1000, "period_increase_factor": 2}


@dataclass
class ZenohSettings:
    mode: str = "peer"
    connect: list[str] = field(default_factory=list)
    listen: list[str] = field(default_factory=list)
    config_file: str | None = None
    overrides: list[str] = field(default_factory=list)

    def build(self) -> zenoh.Config:
        if self.mode not in MODES:
            raise ParameterError(f"zenoh mode {self.mode!r}: expected one of {', '.join(MODES)}")
        if self.config_file:
            path = Path(self.config_file)
            if not path.is_file():
                raise ParameterError(f"zenoh config file {path} does not exist")
            try:
                config = zenoh.Config.from_file(str(path))
            except zenoh.ZError as exc:
                raise ParameterError(f"zenoh config file {path}: {exc}") from None
        else:
            config = zenoh.Config()
        _insert(config, "mode", self.mode)
        _insert(config, "scouting/multicast/enabled", False)
        # Zenoh waits `scouting/delay` (500 ms for a router) for multicast replies before open returns; with
        # multicast off that is a pure wait, and half of a restarted router's time to come back.
        _insert(config, "scouting/delay", 0)
        if self.mode != "client":
            _insert(config, "scouting/gossip/enabled", True)
        if self.connect:
            _insert(config, "connect/endpoints", self.connect)
        # A restarted router is back in well under a second: retry from 100 ms (Zenoh's default: 1 s), at most 1 s.
        _insert(config, "connect/retry", RECONNECT)
        if self.listen:
            _insert(config, "listen/endpoints", self.listen)
        for item in self.overrides:
            key, sep, value = item.partition(":")
            if not sep or not key:
                raise ParameterError(f"zenoh override {item!r}: expected KEY:VALUE, e.g. transport/link/tx/lease:5000")
            try:
                config.insert_json5(key, value if _is_json(value) else json.dumps(value))
            except (zenoh.ZError, ValueError) as exc:
                raise ParameterError(f"zenoh override {item!r}: {exc}") from None
        return config

    def describe(self) -> dict:
        return {
            "mode": self.mode,
            "connect": self.connect,
            "listen": self.listen,
            "config_file": self.config_file,
            "overrides": self.overrides,
        }


def _is_json(text: str) -> bool:
    try:
        json.loads(text)
    except ValueError:
        return False
    return True


def _insert(config: zenoh.Config, key: str, value: object) -> None:
    try:
        config.insert_json5(key, json.dumps(value))
    except (zenoh.ZError, ValueError) as exc:
        raise ParameterError(f"zenoh setting {key}={value!r}: {exc}") from None


def add_arguments(parser: argparse.ArgumentParser) -> None:
    group = parser.add_argument_group("zenoh", "transport settings (defaults: loopback, see also HANDMAP_* variables)")
    group.add_argument("--zenoh-mode", choices=MODES, help="session mode [env HANDMAP_ZENOH_MODE]")
    group.add_argument("--connect", action="append", metavar="ENDPOINT", help="endpoint to connect to (repeatable)")
    group.add_argument("--listen", action="append", metavar="ENDPOINT", help="endpoint to listen on (repeatable)")
    group.add_argument("--zenoh-config", metavar="FILE", help="a Zenoh JSON5 config file as the base")
    group.add_argument(
        "--zenoh-set", action="append", metavar="KEY:VALUE", default=[], help="override a Zenoh config path"
    )


def _split(value: str | None, sep: str) -> list[str]:
    return [part.strip() for part in (value or "").split(sep) if part.strip()]


def settings_for(
    role: str, args: argparse.Namespace | None = None, environ: Mapping[str, str] | None = None
) -> ZenohSettings:
    """Settings for a `role` ("router" or any peer service) from defaults, environment and parsed options."""
    env = os.environ if environ is None else environ
    router = role == "router"
    mode = getattr(args, "zenoh_mode", None) or env.get("HANDMAP_ZENOH_MODE") or ("router" if router else "peer")
    connect = getattr(args, "connect", None) or _split(env.get("HANDMAP_CONNECT"), ",")
    listen = getattr(args, "listen", None) or _split(env.get("HANDMAP_LISTEN"), ",")
    if router:
        listen = listen or [DEFAULT_ROUTER_ENDPOINT]
    else:
        connect = connect or [DEFAULT_ROUTER_ENDPOINT]
        if mode == "peer":
            listen = listen or [DEFAULT_PEER_LISTEN]
    return ZenohSettings(
        mode=mode,
        connect=list(connect),
        listen=list(listen),
        config_file=getattr(args, "zenoh_config", None) or env.get("HANDMAP_ZENOH_CONFIG"),
        overrides=_split(env.get("HANDMAP_ZENOH_SET"), ";") + list(getattr(args, "zenoh_set", None) or []),
    )


def as_argv(args: argparse.Namespace) -> list[str]:
    """The options `add_arguments` declares, from parsed `args` back to arguments (to start another process with
    the same transport settings)."""
    argv: list[str] = []
    if args.zenoh_mode:
        argv += ["--zenoh-mode", args.zenoh_mode]
    for endpoint in args.connect or []:
        argv += ["--connect", endpoint]
    for endpoint in args.listen or []:
        argv += ["--listen", endpoint]
    if args.zenoh_config:
        argv += ["--zenoh-config", args.zenoh_config]
    for item in args.zenoh_set:
        argv += ["--zenoh-set", item]
    return argv
