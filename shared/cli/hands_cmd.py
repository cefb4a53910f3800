"""`handmap hands`: list the known hands and show one (joints, limits, fingertips)."""

from __future__ import annotations

import argparse
import json

import numpy as np

from shared.hands import HandKinematics, hand_names, load_hand


def register(sub: argparse._SubParsersAction) -> None:
    hands = sub.add_parser("hands", help="hand models: list, show")
    hsub = hands.add_subparsers(dest="hands_command", metavar="ACTION", required=True)

    p = hsub.add_parser("list", help="the known hands: name, fingers, joints, actuated DoF")
    p.add_argument("--json", action="store_true", help="print JSON")
    p.set_defaults(func=cmd_list)

    p = hsub.add_parser("show", help="one hand: joint table, fingertips at the zero pose and at mid-range")
    p.add_argument("name", help="hand name, or the path of a hand folder")
    p.add_argument("--json", action="store_true", help="print JSON")
    p.set_defaults(func=cmd_show)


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
