"""compose.yaml and the Zenoh configuration: what the launcher reads and how settings take precedence."""

from __future__ import annotations

import argparse
import subprocess
import sys
from pathlib import Path

import pytest

from shared.apps.launch.compose import ComposeError, interpolate, load_compose, localize, select
from shared.core.errors import HandmapError, ParameterError
from shared.wire.transport import config as zconfig
from shared.wire.transport.keys import Keys, check_name

ROOT = Path(__file__).resolve().parents[1]
COMPOSE = ROOT / "compose.yaml"


def test_compose_file_validates_against_the_compose_specification() -> None:
    command = [sys.executable, "-m", "check_jsonschema", "--builtin-schema", "vendor.compose-spec", str(COMPOSE)]
    run = subprocess.run(command, capture_output=True, text=True)
    assert run.returncode == 0, run.stdout + run.stderr


def test_default_selection_is_the_allegro_graph_on_loopback() -> None:
    specs = load_compose(COMPOSE, {})
    chosen = select(specs)
    assert [s.name for s in chosen] == ["router", "source", "recorder", "metrics", "mapper-allegro", "sim-allegro"]
    assert chosen[0].environment["HANDMAP_LISTEN"] == "tcp/127.0.0.1:7447"
    for spec in chosen[1:]:
        assert spec.environment["HANDMAP_CONNECT"] == "tcp/127.0.0.1:7447"
        assert spec.environment["HANDMAP_LISTEN"] == "tcp/127.0.0.1:0"
        assert spec.restart == "always"
    assert chosen[4].argv == ["mapper", "--hand", "allegro"]


def test_hands_select_their_services_and_variables_interpolate() -> None:
    specs = load_compose(COMPOSE, {"HANDMAP_ROUTER_PORT": "17001", "HANDMAP_RATE": "250"})
    chosen = select(specs, hands=["dlr_hit2", "ubhand4"])
    names = [s.name for s in chosen]
    assert names[:4] == ["router", "source", "recorder", "metrics"]
    assert names[4:] == ["mapper-dlr_hit2", "sim-dlr_hit2", "mapper-ubhand4", "sim-ubhand4"]
    assert chosen[0].environment["HANDMAP_LISTEN"] == "tcp/127.0.0.1:17001"
    assert chosen[1].environment["HANDMAP_RATE"] == "250"
    assert len(select(specs, profiles=["all-hands"])) == 12
    with pytest.raises(ComposeError, match="no services for hands"):
        select(specs, hands=["nonexistent"])


def test_interpolation_forms() -> None:
    env = {"A": "1", "E": ""}
    assert interpolate("${A}-${B:-x}-${E:-d}-${E-d}-$$", env, "t") == "1-x-d--$"
    with pytest.raises(ComposeError, match="B is required"):
        interpolate("${B:?}", env, "t")


def test_localize_rewrites_service_hosts_and_wildcards_only() -> None:
    names = {"router"}
    assert localize("tcp/router:7447", names) == "tcp/127.0.0.1:7447"
    assert localize("tcp/0.0.0.0:0,tcp/10.0.0.2:7447", names) == "tcp/127.0.0.1:0,tcp/10.0.0.2:7447"


def test_broken_compose_files_name_the_problem(tmp_path: Path) -> None:
    bad = tmp_path / "compose.yaml"
    bad.write_text("services: [")
    with pytest.raises(ComposeError, match="not valid YAML"):
        load_compose(bad, {})
    bad.write_text("services:\n  a:\n    entrypoint: [python]\n")
    with pytest.raises(ComposeError, match="needs the handmap command"):
        load_compose(bad, {})
    bad.write_text("services:\n  a:\n    command: [router]\n    depends_on: [b]\n")
    with pytest.raises(ComposeError, match="unknown services"):
        load_compose(bad, {})
    with pytest.raises(ComposeError, match="cannot read"):
        load_compose(tmp_path / "missing.yaml", {})


def _args(**values) -> argparse.Namespace:
    parser = argparse.ArgumentParser()
    zconfig.add_arguments(parser)
    argv = []
    for key, value in values.items():
        for v in value if isinstance(value, list) else [value]:
            argv += [f"--{key.replace('_', '-')}", v]
    return parser.parse_args(argv)


def test_zenoh_defaults_are_loopback_without_multicast() -> None:
    peer = zconfig.settings_for("mapper", _args(), environ={}).build()
    assert peer.get_json("mode") == '"peer"'
    assert peer.get_json("connect/endpoints") == '["tcp/127.0.0.1:7447"]'
    assert peer.get_json("listen/endpoints") == '["tcp/127.0.0.1:0"]'
    assert peer.get_json("scouting/multicast/enabled") == "false"
    router = zconfig.settings_for("router", _args(), environ={}).build()
    assert router.get_json("listen/endpoints") == '["tcp/127.0.0.1:7447"]'


def test_command_line_beats_environment_and_overrides_come_last() -> None:
    env = {"HANDMAP_CONNECT": "tcp/127.0.0.1:1111", "HANDMAP_ZENOH_SET": "transport/link/tx/lease:3000"}
    s = zconfig.settings_for("source", _args(connect="tcp/127.0.0.1:2222"), environ=env)
    assert s.connect == ["tcp/127.0.0.1:2222"]
    cfg = zconfig.settings_for("source", _args(zenoh_set="transport/link/tx/lease:4000"), environ=env).build()
    assert cfg.get_json("transport/link/tx/lease") == "4000"
    assert zconfig.settings_for("source", _args(), environ=env).build().get_json("transport/link/tx/lease") == "3000"


@pytest.mark.parametrize(
    ("settings", "match"),
    [
        ({"mode": "sideways"}, "zenoh mode"),
        ({"overrides": ["no-colon"]}, "expected KEY:VALUE"),
        ({"config_file": "/nonexistent/zenoh.json5"}, "does not exist"),
    ],
)
def test_bad_zenoh_settings_are_errors(settings: dict, match: str) -> None:
    with pytest.raises(ParameterError, match=match):
        zconfig.ZenohSettings(**settings).build()


def test_session_and_hand_names_must_be_one_key_chunk() -> None:
    assert Keys("lab-1").command("allegro") == "handmap/lab-1/th/allegro/command"
    for bad in ("a/b", "*", "", "x y"):
        with pytest.raises(HandmapError):
            Keys(bad)


# --- the per-hand template ------------------------------------------------------------------------------------


def _copy_hand(src: str, dest: Path, name: str) -> Path:
    """A copy of a built-in hand folder under a new hand name."""
    import shutil

    shutil.copytree(ROOT / "hands" / src, dest)
    toml = dest / "hand.toml"
    toml.write_text(toml.read_text().replace(f'name = "{src}"', f'name = "{name}"', 1))
    return dest


def test_a_hand_by_path_gets_the_template_instantiated(tmp_path: Path) -> None:
    from shared.apps.launch.compose import hand_location

    folder = _copy_hand("allegro", tmp_path / "my hand+v2", "my_allegro")
    location = hand_location(str(folder))
    assert location == str(folder.resolve())
    specs = load_compose(COMPOSE, {"HANDMAP_ROUTER_PORT": "17002", "HANDMAP_MODE": "joint"}, hands=[location])
    chosen = select(specs, hands=[location])
    names = [s.name for s in chosen]
    assert names == ["router", "source", "recorder", "metrics", "mapper-my_hand_v2", "sim-my_hand_v2"]
    mapper, sim = chosen[4:]
    assert mapper.argv == ["mapper", "--hand", location] and sim.argv == ["sim", "--hand", location]
    assert mapper.hand == sim.hand == location
    assert mapper.environment["HANDMAP_MODE"] == "joint"
    assert mapper.environment["HANDMAP_CONNECT"] == "tcp/127.0.0.1:17002"  # interpolated and localized
    assert mapper.depends_on == ["router"] and mapper.restart == "always" and not mapper.profiles
    for spec in chosen:
        check_name(spec.name, "service name")


def test_template_instances_get_unique_names_and_names_of_folders_stay_names(tmp_path: Path) -> None:
    from shared.apps.launch.compose import hand_location

    assert hand_location("allegro") == "allegro"
    assert hand_location(str(ROOT / "hands" / "allegro")) == "allegro"  # the built-in folder: its services
    copy = hand_location(str(_copy_hand("allegro", tmp_path / "allegro", "allegro2")))
    specs = load_compose(COMPOSE, {}, hands=["allegro", copy])
    chosen = [s.name for s in select(specs, hands=["allegro", copy])]
    assert chosen[4:] == ["mapper-allegro", "sim-allegro", "mapper-allegro-2", "sim-allegro-2"]
    assert specs["mapper-allegro-2"].argv == ["mapper", "--hand", copy]
    # Services picked by name bring the asked-for hands' services along (the pipeline benchmark).
    assert [s.name for s in select(specs, hands=[copy], names=["router", "source"])] == [
        "router",
        "source",
        "mapper-allegro-2",
        "sim-allegro-2",
    ]


def test_built_in_hands_services_are_the_template_written_out() -> None:
    """docker compose runs the concrete services; the launcher instantiates the template: the two must agree."""
    import yaml

    from shared.apps.launch.compose import TEMPLATE_KEY, instantiate

    doc = yaml.safe_load(COMPOSE.read_text())
    hands = {body["labels"]["org.handmap.hand"] for body in doc["services"].values() if "labels" in body}
    assert hands == {"allegro", "dlr_hit2", "ubhand4", "three_finger"}
    for hand in hands:
        made = instantiate(doc[TEMPLATE_KEY], hand, set())
        assert set(made) == {f"mapper-{hand}", f"sim-{hand}"}
        for name, body in made.items():
            concrete = {k: v for k, v in doc["services"][name].items() if k != "profiles"}
            assert concrete == body, name


def test_a_compose_file_without_the_template_names_the_hands_it_serves(tmp_path: Path) -> None:
    bare = tmp_path / "compose.yaml"
    bare.write_text("services:\n  router:\n    command: [router]\n")
    with pytest.raises(ComposeError, match="no x-handmap-hand-services"):
        load_compose(bare, {}, hands=["/some/hand"])
