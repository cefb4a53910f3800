"""Reading compose.yaml into the local processes it describes.

Only what a local run needs is read: command (and entrypoint), environment with `${VAR}`, `${VAR:-default}`,
`${VAR-default}` and `$$` interpolation, depends_on, restart, profiles and labels. Hosts that name a compose
service, and 0.0.0.0, are rewritten to 127.0.0.1, so a local run listens on loopback only.
"""

from __future__ import annotations

import os
import re
import sys
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import overload

import yaml

from shared.apps.launch.services import SERVICES
from shared.core.errors import HandmapError
from shared.core.paths import PROJECT_ROOT
from shared.models.hands.registry import _hand_folders, find_hand

HAND_LABEL = "org.handmap.hand"
# The per-hand services (a mapper and a simulator), once, with placeholders: compose.yaml's comments say more.
TEMPLATE_KEY = "x-handmap-hand-services"
# A service field (compose ignores `x-` fields): the launcher keeps a warm standby process of the service.
STANDBY_KEY = "x-handmap-standby"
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
    # The launcher keeps a warm standby of the service (`x-handmap-standby`; shared/apps/launch/standby.py).
    standby: bool = False

    def command(self) -> list[str]:
        """The local process: this interpreter (no PATH lookup, same venv) running the service's module, or the
        handmap CLI for any other command."""
        if self.argv and self.argv[0] in SERVICES:
            return [sys.executable, "-m", f"services.{self.argv[0]}", *self.argv[1:]]
        return [sys.executable, "-m", "shared.apps.cli.main", *self.argv]


def default_compose_file() -> Path:
    here = Path.cwd() / "compose.yaml"
    return here if here.is_file() else PROJECT_ROOT / "compose.yaml"


def interpolate(value: str, env: Mapping[str, str], where: str) -> str:
    def one(m: re.Match) -> str:
        if m.group(0) == "$$":
            return "$"
        name = m.group(1) or m.group(4)
        op, arg = m.group(2), m.group(3) or ""
        current = env.get(name)
        if op in (":-", "-"):
            use_default = current is None or (op == ":-" and current == "")
            return arg if use_default or current is None else current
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


def hand_location(hand: str) -> str:
    """What the services get as `--hand`: a hand found by name stays its name (the services look it up the same
    way: they inherit HANDMAP_HANDS_PATH); a hand given by path becomes the absolute path of its folder, since the
    services run in the compose file's folder, not the caller's. A path to a folder that its name finds too (e.g.
    `hands/allegro`) is that name, so the hand's concrete services serve it."""

    folder = find_hand(hand).resolve()
    named = _hand_folders().get(folder.name)
    if named is not None and named.resolve() == folder:
        return folder.name
    location = str(folder)
    if "," in location:  # HANDMAP_HANDS is comma-separated
        raise ComposeError(f"hand folder {location!r}: a ',' in the path cannot be passed to the services")
    return location


def hand_id(location: str) -> str:
    """A name for a hand's services (`mapper-<id>`): the hand's name, or its folder's name with every character
    that a service name cannot hold (`check_name`) replaced by '_'."""
    name = Path(location).name if (os.sep in location or Path(location).is_absolute()) else location
    return re.sub(r"[^A-Za-z0-9_.\-]", "_", name).strip(".") or "hand"


@overload
def _fill(value: str, values: Mapping[str, str]) -> str: ...
@overload
def _fill(value: object, values: Mapping[str, str]) -> object: ...
def _fill(value: object, values: Mapping[str, str]) -> object:
    """The template's placeholders `{hand}` and `{hand_id}` replaced, in keys and values, recursively."""
    if isinstance(value, str):
        for k, v in values.items():
            value = value.replace("{" + k + "}", v)
        return value
    if isinstance(value, dict):
        return {_fill(k, values): _fill(v, values) for k, v in value.items()}
    if isinstance(value, list):
        return [_fill(v, values) for v in value]
    return value


def instantiate(template: Mapping[str, object], location: str, taken: set[str]) -> dict[str, dict]:
    """The per-hand services of `template` (TEMPLATE_KEY's mapping: service name -> body, with placeholders) for
    the hand at `location` (a name, or a folder's absolute path): `{hand}` becomes the location, `{hand_id}` a
    service-name-safe id, made unique against the service names `taken`."""
    base = hand_id(location)
    for n in range(1, 1000):
        ident = base if n == 1 else f"{base}-{n}"
        bodies = {_fill(name, {"hand_id": ident, "hand": location}): body for name, body in template.items()}
        if not set(bodies) & taken:
            break
    out: dict[str, dict] = {}
    for name, body in bodies.items():
        body = _fill(body, {"hand": location, "hand_id": ident})
        if not isinstance(body, dict):
            raise ComposeError(f"{TEMPLATE_KEY}.{name}: expected a mapping")
        body.pop("profiles", None)  # an instance runs because its hand was asked for
        labels = body.get("labels") or {}
        if isinstance(labels, list):
            labels = dict(item.split("=", 1) for item in labels if "=" in item)
        body["labels"] = {**labels, HAND_LABEL: location}
        out[name] = body
    return out


def load_compose(path: Path, env: Mapping[str, str], hands: list[str] | None = None) -> dict[str, ServiceSpec]:
    """Every service of the file, interpolated with `env` and localized for loopback; with `hands` (names, or
    folders' absolute paths: `hand_location`), the per-hand template instantiated for each one that no concrete
    service serves."""
    try:
        doc = yaml.safe_load(path.read_text())
    except OSError as exc:
        raise ComposeError(f"{path}: cannot read it ({exc.strerror})") from None
    except yaml.YAMLError as exc:
        raise ComposeError(f"{path}: not valid YAML ({exc})") from None
    services = (doc or {}).get("services") if isinstance(doc, dict) else None
    if not isinstance(services, dict) or not services:
        raise ComposeError(f"{path}: no services")
    services = dict(services)
    template = doc.get(TEMPLATE_KEY)
    served = {_labels(body).get(HAND_LABEL) for body in services.values() if isinstance(body, dict)}
    for hand in hands or []:
        if hand in served:
            continue
        if not isinstance(template, dict) or not template:
            raise ComposeError(
                f"no services for hands [{hand!r}], and {path} has no {TEMPLATE_KEY} to make them from; it serves "
                f"{', '.join(sorted(h for h in served if h))}"
            )
        services.update(instantiate(template, hand, set(services)))
        served.add(hand)
    names = set(services)
    specs = {}
    for name, body in services.items():
        where = f"{path}: services.{name}"
        if not isinstance(body, dict):
            raise ComposeError(f"{where}: expected a mapping")
        specs[name] = _spec(name, body, names, env, where)
    return specs


def _labels(body: object) -> dict:
    labels = (body.get("labels") if isinstance(body, dict) else None) or {}
    if isinstance(labels, list):
        labels = dict(item.split("=", 1) for item in labels if "=" in item)
    return labels


def _spec(name: str, body: dict, names: set[str], env: Mapping[str, str], where: str) -> ServiceSpec:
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
    return ServiceSpec(
        name=name,
        argv=argv,
        environment=environment,
        depends_on=depends,
        restart=restart,
        max_restarts=max_restarts,
        profiles=list(body.get("profiles") or []),
        hand=_labels(body).get(HAND_LABEL),
        standby=_flag(body.get(STANDBY_KEY, "0"), env, f"{where}.{STANDBY_KEY}"),
    )


def _flag(value: object, env: Mapping[str, str], where: str) -> bool:
    """A yes/no field of a service (compose's booleans, or a `${VAR:-default}` that interpolates to one)."""
    text = interpolate(str(value), env, where).strip().lower()
    if text in ("1", "true", "yes", "on"):
        return True
    if text in ("0", "false", "no", "off", ""):
        return False
    raise ComposeError(f"{where}: {value!r}; expected true or false (1/0)")


def select(
    specs: dict[str, ServiceSpec],
    hands: list[str] | None = None,
    profiles: list[str] | None = None,
    names: list[str] | None = None,
) -> list[ServiceSpec]:
    """The services to run, dependencies first.

    Compose's rule decides by default: services without profiles plus those of the active `profiles`. With
    `hands`, hand services are chosen by their hand label instead (a hand no service serves is an error).
    `names` picks services explicitly (their dependencies come along), and with `hands` the hands' services too.
    """
    profiles = profiles or []
    if names:
        unknown = [n for n in names if n not in specs]
        if unknown:
            raise ComposeError(f"unknown services {unknown}; the file has {', '.join(specs)}")
        chosen = set(names) | {s.name for s in specs.values() if hands and s.hand is not None and s.hand in hands}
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
