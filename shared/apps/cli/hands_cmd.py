"""`handmap hands`: list the known hands, show one (joints, limits, fingertips), propose a folder from a URDF
(`init`) and check a folder against the whole contract (`check`)."""

from __future__ import annotations

import argparse
import json
import time

import numpy as np

from shared.core.errors import ParameterError
from shared.models.hands import HandKinematics, hand_names, load_hand


def register(sub: argparse._SubParsersAction) -> None:
    hands = sub.add_parser("hands", help="hand models: list, show, init, check, workspace")
    hsub = hands.add_subparsers(dest="hands_command", metavar="ACTION", required=True)

    p = hsub.add_parser("list", help="the known hands: name, fingers, joints, actuated DoF")
    p.add_argument("--json", action="store_true", help="print JSON")
    p.set_defaults(func=cmd_list)

    p = hsub.add_parser("show", help="one hand: joint table, fingertips at the zero pose and at mid-range")
    p.add_argument("name", help="hand name, or the path of a hand folder")
    p.add_argument("--json", action="store_true", help="print JSON")
    p.set_defaults(func=cmd_show)

    p = hsub.add_parser("init", help="propose a complete hand folder from a URDF alone, saying what it decided and why")
    p.add_argument("urdf", help="the robot hand's URDF (its meshes are copied with it)")
    p.add_argument("--out", help="folder to write (default: ./<robot name>)")
    p.add_argument("--json", action="store_true", help="print JSON")
    p.set_defaults(func=cmd_init)

    p = hsub.add_parser("check", help="the whole hand-folder contract: PASS / WARN / FAIL per item, exit 1 on FAIL")
    p.add_argument("folder", help="hand folder, or hand name")
    p.add_argument("--json", action="store_true", help="print JSON")
    p.set_defaults(func=cmd_check)

    p = hsub.add_parser(
        "workspace",
        help="build (or load from the cache) the workspace-based mapping data of a hand pair and summarize it",
    )
    p.add_argument("primary", metavar="PH", help="primary hand name or folder (e.g. paradigmatic)")
    p.add_argument("target", metavar="TH", help="target hand name or folder")
    p.add_argument("--json", action="store_true", help="print JSON")
    p.add_argument(
        "--no-reach", action="store_true", help="skip the TH closest-approach computation (about 1 s per pair)"
    )
    p.set_defaults(func=cmd_workspace)


def summary(hand: HandKinematics) -> dict:
    cfg = hand.config
    return {
        "name": hand.name,
        "title": cfg.title,
        "role": cfg.role,
        "approximation": cfg.approximation,
        "fingers": list(hand.fingers),
        "joints": len(hand.full_joint_names),
        "actuated": hand.nq,
        "folder": str(cfg.folder),
    }


def details(hand: HandKinematics) -> dict:
    cfg = hand.config
    joints = []
    for f in cfg.fingers:
        for name in f.joints:
            u = hand.urdf.joint(name)
            entry = {"name": name, "finger": f.name, "lower": u.lower, "upper": u.upper}
            if name in cfg.coupled:
                driver, mult, off = cfg.coupled[name]
                entry["coupled"] = {"driver": driver, "multiplier": mult, "offset": off}
            if name in cfg.joint_map:
                m = cfg.joint_map[name]
                entry["from"] = {"joint": m.source, "scale": m.scale, "offset": m.offset}
            joints.append(entry)

    def tips(q: np.ndarray) -> dict:
        return {f: [round(float(v), 6) for v in p] for f, p in zip(hand.fingers, hand.tip_positions(q))}

    return {
        **summary(hand),
        "joint_table": joints,
        "tips_zero_m": tips(np.zeros(hand.nq)),
        "tips_mid_range_m": tips(hand.mid_range()),
    }


def cmd_list(args: argparse.Namespace) -> int:
    rows = [summary(load_hand(name)) for name in hand_names()]
    if args.json:
        print(json.dumps(rows, indent=2))
        return 0
    print(f"{'name':<14} {'fingers':<36} {'joints':>6} {'actuated':>8}  title")
    for r in rows:
        title = r["title"] + (" [approximation]" if r["approximation"] and "approx" not in r["title"] else "")
        print(f"{r['name']:<14} {','.join(r['fingers']):<36} {r['joints']:>6} {r['actuated']:>8}  {title}")
    return 0


def cmd_show(args: argparse.Namespace) -> int:
    info = details(load_hand(args.name))
    if args.json:
        print(json.dumps(info, indent=2))
        return 0
    print(f"{info['name']}: {info['title']} ({info['role']} hand{', approximation' if info['approximation'] else ''})")
    print(f"folder {info['folder']}; {info['joints']} joints, {info['actuated']} actuated\n")
    print(f"{'joint':<18} {'finger':<7} {'lower':>8} {'upper':>8}  notes")
    for j in info["joint_table"]:
        notes = []
        if "coupled" in j:
            c = j["coupled"]
            notes.append(f"= {c['multiplier']:g} * {c['driver']} + {c['offset']:g}")
        if "from" in j:
            m = j["from"]
            notes.append(f"<- {m['scale']:g} * {m['joint']} + {m['offset']:g}")
        print(f"{j['name']:<18} {j['finger']:<7} {j['lower']:>8.4f} {j['upper']:>8.4f}  {'; '.join(notes)}")
    for label, key in (("zero pose", "tips_zero_m"), ("mid-range", "tips_mid_range_m")):
        print(f"\nfingertips at the {label} [mm, hand frame]")
        for finger, p in info[key].items():
            print(f"  {finger:<7} " + " ".join(f"{1000 * v:9.2f}" for v in p))
    return 0


def workspace_summary(primary: str, target: str, reach: bool = True) -> dict:
    """The workspace data of a hand pair (built or loaded from the cache) as a summary, per thumb–finger pair."""
    from shared.algorithms.mapping import resolve_parameters
    from shared.algorithms.mapping.reach import closest_approach
    from shared.algorithms.mapping.workspace_cache import cache_path, load_or_build

    ph, th = load_hand(primary), load_hand(target)
    for hand, role, arg in ((ph, "primary", "PH"), (th, "target", "TH")):
        if hand.config.role != role:
            raise ParameterError(f"{arg} must be a {role} hand; {hand.name!r} has role {hand.config.role!r}")
    params = resolve_parameters(th.config.mapping, {"mode": "workspace"})
    started = time.perf_counter()
    ws, from_cache = load_or_build(ph, th, params)
    seconds = time.perf_counter() - started
    pairs = []
    for p in ws.pairs:
        entry = {
            "finger": p.finger,
            "source": p.source,
            "ph_hull_volume_cm3": round(p.ph_hull.volume * 1e6, 3),
            "th_hull_volume_cm3": None if p.th_hull is None else round(p.th_hull.volume * 1e6, 3),
            "b": round(p.b, 4),
            "ph_voxels": p.ph_voxels,
            "th_voxels": p.th_voxels,
            "grid_nodes": int(p.grid.size),
            "th_g_mm": [round(float(v) * 1e3, 2) for v in p.th_centroid],
        }
        if reach:
            entry["th_closest_approach_mm"] = round(closest_approach(th, p.finger).distance * 1e3, 4)
        pairs.append(entry)
    return {
        "primary": ph.name,
        "target": th.name,
        "key": ws.key,
        "cache_path": str(cache_path(ph, th, params)),
        "from_cache": from_cache,
        "seconds": round(seconds, 4),  # this call: the build, or the cache load
        "build_seconds": round(ws.build_seconds, 4),  # the build that produced the data
        "parameters": params.workspace_key(),
        "pairs": pairs,
    }


def cmd_workspace(args: argparse.Namespace) -> int:
    info = workspace_summary(args.primary, args.target, reach=not args.no_reach)
    if args.json:
        print(json.dumps(info, indent=2))
        return 0
    how = "loaded from the cache" if info["from_cache"] else "built"
    print(
        f"{info['primary']} -> {info['target']}: {how} in {info['seconds']:.3f} s (build {info['build_seconds']:.2f} s)"
    )
    print(f"cache {info['cache_path']}")
    print(f"parameters {info['parameters']}\n")
    print(
        f"{'finger':<7} {'from':<7} {'PH H cm3':>9} {'TH H cm3':>9} {'b':>7} "
        f"{'PH vox':>7} {'TH vox':>7} {'reach mm':>9}"
    )
    for p in info["pairs"]:
        th_vol = "-" if p["th_hull_volume_cm3"] is None else f"{p['th_hull_volume_cm3']:.2f}"
        reach = p.get("th_closest_approach_mm")
        reach_s = "-" if reach is None else f"{reach:.3f}"
        print(
            f"{p['finger']:<7} {p['source']:<7} {p['ph_hull_volume_cm3']:>9.2f} {th_vol:>9} {p['b']:>7.3f} "
            f"{p['ph_voxels']:>7} {p['th_voxels']:>7} {reach_s:>9}"
        )
    return 0


def cmd_init(args: argparse.Namespace) -> int:
    from pathlib import Path

    from shared.apps.hand_contract import collision_model_item
    from shared.models.hands.propose import propose, write_folder
    from shared.models.hands.registry import load_hand

    proposal = propose(Path(args.urdf))
    out = write_folder(proposal, Path(args.out) if args.out else Path(proposal.name))
    collisions = collision_model_item(load_hand(str(out)))
    if args.json:
        print(json.dumps({**proposal.summary(), "folder": str(out), "collision_model": collisions.data}, indent=2))
        return 0
    n = len(proposal.fingers)
    print(f"{proposal.urdf} -> {out} ({proposal.seconds:.2f} s): a {proposal.side} hand, {n} fingers")
    for note in proposal.notes:
        print(f"  - {note}")
    for f in proposal.fingers:
        print(f"  {f.name:<7} {', '.join(f.joints)}; tip {f.tip}: {f.why}")
    print(f"  collision model ({collisions.status}): {collisions.detail}")
    print(f"\nwrote {out / 'hand.toml'}, {out / 'hand.urdf'}, {out / 'README.md'}; edit any guess, then")
    print(f"  handmap hands show {out}\n  handmap hands check {out}")
    return 0


def cmd_check(args: argparse.Namespace) -> int:
    from pathlib import Path

    from shared.apps.hand_contract import FAIL, check_folder
    from shared.models.hands.registry import find_hand

    folder = Path(args.folder)
    report = check_folder(folder if (folder / "hand.toml").is_file() else find_hand(args.folder))
    if args.json:
        print(json.dumps(report.summary(), indent=2))
    else:
        for item in report.items:
            print(f"{item.status}  {item.name:<14} {item.detail}")
        print(f"\n{report.folder}: {report.status}")
    return 1 if report.status == FAIL else 0
