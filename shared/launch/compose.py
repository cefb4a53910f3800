"""Reading compose.yaml into the local processes it describes.

Only what a local run needs is read: command (and entrypoint), environment with `${VAR}`, `${VAR:-default}`,
`${VAR-default}` and `$$` interpolation, depends_on, restart, profiles and labels. Hosts that name a compose
service, and 0.0.0.0, are rewritten to 127.0.0.1, so a local run listens on loopback only.
"""

from __future__ import annotations

import re
import sys
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path

import yaml

from shared.errors import HandmapError

HAND_LABEL = "org.handmap.hand"
RESTART_POLICIES = ("no", "always", "on-failure", "unless-stopped")
_VAR = re.compile(r"\$\$|\$\{([A-Za-z_][A-Za-z0-9_]*)(?:(:?[-?])([^}]*))?\}|\$([A-Za-z_][A-Za-z0-9_]*)")
_ENDPOINT_HOST = re.compile(r"^(?P<proto>[a-z]+)/(?P<host>[^:/\[\]]+):(?P<port>\d+)$")


class ComposeError(HandmapError):
    """A compose file handmap cannot run: unreadable, not YAML, or a service definition it cannot use."""


@dataclass
class ServiceSpec:
    name: str
    argv: list[str]  # the handmap command line after the program name, e.g. ["mapper", "--hand", "allegro"]
    environment: dict[str, str]
    depends_on: list[str] = field(default_factory=list)
    restart: str = "no"
    max_restarts: int | None = None  # on-failure:N
    profiles: list[str] = field(default_factory=list)
    hand: str | None = None

    def command(self) -> list[str]:
        """The local process: this interpreter (no PATH lookup, same venv) running the service's module, or the
        handmap CLI for any other command."""
        from shared.cli.services_cmd import SERVICES

        if self.argv and self.argv[0] in SERVICES:
            return [sys.executable, "-m", f"services.{self.argv[0]}", *self.argv[1:]]
        return [sys.executable, "-m", "shared.cli.main", *self.argv]


def default_compose_file() -> Path:
    here = Path.cwd() / "compose.yaml"
    return here if here.is_file() else Path(__file__).resolve().parents[2] / "compose.yaml"


def interpolate(value: str, env: Mapping[str, str], where: str) -> str:
    def one(m: re.Match) -> str:
        if m.group(0) == "$$":
            return "$"
        name = m.group(1) or m.group(4)
        op, arg = m.group(2), m.group(3) or ""
        current = env.get(name)
        if op in (":-", "-"):
            use_default = current is None or (op == ":-" and current == "")
            return arg if use_default else current
        if op in (":?", "?"):
            if current is None or (op == ":?" and current == ""):
                raise ComposeError(f"{where}: variable {name} is required: {arg or 'not set'}")
            return current
        return current or ""

    return _VAR.sub(one, value)


def localize(value: str, service_names: set[str]) -> str:
    """tcp/<service>:port and tcp/0.0.0.0:port → tcp/127.0.0.1:port, for each comma-separated endpoint."""
    parts = []
    for endpoint in value.split(","):
        m = _ENDPOINT_HOST.match(endpoint.strip())
        if m and (m["host"] in service_names or m["host"] == "0.0.0.0"):
            endpoint = f"{m['proto']}/127.0.0.1:{m['port']}"
        parts.append(endpoint)
    return ",".join(parts)


def _strings(value: object, where: str) -> list[str]:
    if isinstance(value, str):
        return value.split()
    if isinstance(value, list) and all(isinstance(v, str | int | float) for v in value):
        return [str(v) for v in value]
    raise ComposeError(f"{where}: expected a string or a list of strings, got {value!r}")


def load_compose(path: Path, env: Mapping[str, str]) -> dict[str, ServiceSpec]:
    """Every service of the file, interpolated with `env` and localized for loopback."""
    try:
        doc = yaml.safe_load(path.read_text())
    except OSError as exc:
        raise ComposeError(f"{path}: cannot read it ({exc.strerror})") from None
    except yaml.YAMLError as exc:
        raise ComposeError(f"{path}: not valid YAML ({exc})") from None
    services = (doc or {}).get("services") if isinstance(doc, dict) else None
    if not isinstance(services, dict) or not services:
        raise ComposeError(f"{path}: no services")
    names = set(services)
    specs = {}
    for name, body in services.items():
        where = f"{path}: services.{name}"
        if not isinstance(body, dict):
            raise ComposeError(f"{where}: expected a mapping")
        entry = _strings(body.get("entrypoint", ["handmap"]), f"{where}.entrypoint")
        if not entry or Path(entry[0]).name != "handmap":
            raise ComposeError(f"{where}.entrypoint: a local run needs the handmap command, got {entry}")
        argv = entry[1:] + _strings(body.get("command", []), f"{where}.command")
        raw_env = body.get("environment") or {}
        if isinstance(raw_env, list):
            raw_env = dict(item.split("=", 1) if "=" in item else (item, env.get(item, "")) for item in raw_env)
        environment = {
            str(k): localize(interpolate(str(v), env, f"{where}.environment.{k}"), names)
            for k, v in raw_env.items()
            if v is not None
        }
        argv = [interpolate(a, env, f"{where}.command") for a in argv]
        depends = body.get("depends_on") or []
        depends = list(depends) if isinstance(depends, list | dict) else []
        unknown = [d for d in depends if d not in names]
        if unknown:
            raise ComposeError(f"{where}.depends_on: unknown services {unknown}")
        restart, max_restarts = str(body.get("restart", "no")), None
        if restart.startswith("on-failure:"):
            restart, count = restart.split(":", 1)
            max_restarts = int(count)
        if restart not in RESTART_POLICIES:
            raise ComposeError(f"{where}.restart: {restart!r}; expected one of {', '.join(RESTART_POLICIES)}")
        labels = body.get("labels") or {}
        if isinstance(labels, list):
            labels = dict(item.split("=", 1) for item in labels if "=" in item)
        specs[name] = ServiceSpec(
            name=name,
            argv=argv,
            environment=environment,
            depends_on=depends,
            restart=restart,
            max_restarts=max_restarts,
            profiles=list(body.get("profiles") or []),
            hand=labels.get(HAND_LABEL),
        )
    return specs


def select(
    specs: dict[str, ServiceSpec],
    hands: list[str] | None = None,
    profiles: list[str] | None = None,
    names: list[str] | None = None,
) -> list[ServiceSpec]:
    """The services to run, dependencies first.

    Compose's rule decides by default: services without profiles plus those of the active `profiles`. With
    `hands`, hand services are chosen by their hand label instead (a hand no service serves is an error).
    `names` picks services explicitly (their dependencies come along).
    """
    profiles = profiles or []
    if names:
        unknown = [n for n in names if n not in specs]
        if unknown:
            raise ComposeError(f"unknown services {unknown}; the file has {', '.join(specs)}")
        chosen = set(names)
    else:
        chosen = set()
        for spec in specs.values():
            if hands and spec.hand is not None:
                if spec.hand in hands:
                    chosen.add(spec.name)
            elif not spec.profiles or set(spec.profiles) & set(profiles):
                chosen.add(spec.name)
        served = {s.hand for s in specs.values() if s.hand}
        missing = [h for h in hands or [] if h not in served]
        if missing:
            raise ComposeError(f"no services for hands {missing}; compose.yaml serves {', '.join(sorted(served))}")
    ordered: list[ServiceSpec] = []

    def visit(name: str, path: tuple[str, ...]) -> None:
        if name in path:
            raise ComposeError(f"dependency cycle: {' -> '.join((*path, name))}")
        if any(s.name == name for s in ordered):
            return
        for dep in specs[name].depends_on:
            visit(dep, (*path, name))
        ordered.append(specs[name])

    for name in specs:
        if name in chosen:
            visit(name, ())
    return ordered
