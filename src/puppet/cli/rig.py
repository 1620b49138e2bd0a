"""``puppet rig``: list, inspect, check and query rigs from the command line."""

from __future__ import annotations

import json

from ..errors import PuppetError
from .actions import action, group


def register(sub) -> None:
    rs = group(sub, "rig", "list, inspect, check and evaluate rigs",
               "Rigs are built-in names (see 'puppet rig list') or rig files (.json).")
    action(rs, "list", cmd_list, "built-in characters and rigs")
    action(rs, "info", cmd_info, "keys, settings and character of a rig", "RIG")
    action(rs, "check", cmd_check, "validate a rig file (exit 0 if good, 2 with the problem if not)", "RIG")

    q = action(rs, "pose", cmd_pose, "the pose at a handle position, as JSON", "RIG")
    q.add_argument("--handle", required=True, metavar="X,Y,Z", type=parse_xyz, help="handle position, metres")
    q.add_argument("--degrees", action="store_true", help="joint rotations as ZXY Euler angles in degrees")

    q = action(rs, "new", cmd_new, "write an empty rig for a character")
    q.add_argument("character", help="built-in character name or a character file (.glb .gltf .vrm .bvh .json; "
                   "import options after '?', e.g. hero.glb?skin=1, mocap.bvh?scale=0.01)")
    q.add_argument("--out", required=True, help="rig file to write")

    q = action(rs, "retarget", cmd_retarget, "move a rig's keys onto another character (humanoid maps or --map)",
               "RIG", description="Every key keeps its handle (scaled by the characters' leg lengths) and its "
               "pose, bone by bone, measured from each character's own rest; prints the median and worst "
               "angle between the source's and the new rig's bone directions.")
    q.add_argument("--to", required=True, metavar="CHARACTER", help="the target: built-in name or character file")
    q.add_argument("--out", required=True, help="rig file to write")
    q.add_argument("--map", metavar="FILE", help="joint map (puppet-joint-map: source joint → target joint) "
                   "instead of humanoid maps, for non-humanoids")
    q.add_argument("--humanoid", metavar="FILE", help="the target's humanoid map file (*.humanoid.json; default: "
                   "its own, one beside its file, or one guessed from its joint names)")
    q.add_argument("--no-scale", action="store_true", help="keep the handle positions as they are")


def parse_xyz(text: str):
    """``"x,y,z"`` → three floats (argparse type)."""
    import argparse
    import math

    parts = text.replace(" ", "").split(",")
    try:
        values = [float(v) for v in parts]
    except ValueError:
        values = []
    if len(values) != 3 or not all(math.isfinite(v) for v in values):
        raise argparse.ArgumentTypeError(f"expected three finite numbers like 0,1.2,0.4, got {text!r}")
    return values


def cmd_list(args) -> int:
    from .. import rigs
    from ..engine import characters

    print("characters:", ", ".join(characters.names()))
    print("rigs:      ", ", ".join(rigs.names()))
    return 0


def cmd_info(args) -> int:
    from ..engine.rig import key_label
    from ..rigs import open_rig

    rig = open_rig(args.rig)
    sk = rig.skeleton
    what = rig.character or (f"file {sk.source.path}" if sk.source is not None else "(embedded) " + sk.name)
    print(f"rig {rig.name or args.rig}: character {what}, "
          f"{len(sk)} joints, {len(rig)} keys")
    print("settings: " + ", ".join(f"{k}={v}" for k, v in rig.settings.items()))
    if rig.ik is not None:
        print(f"ik: effector {rig.ik.effector}, chain {' > '.join(rig.ik.chain)}")
    for i, key in enumerate(rig.keys):
        x, y, z = key.position
        print(f"  {key_label(i)}: handle ({x:+.3f}, {y:+.3f}, {z:+.3f}) m")
    return 0


def cmd_check(args) -> int:
    from ..rigs import open_rig

    rig = open_rig(args.rig)
    rig.refit()
    print(f"{args.rig}: ok ({len(rig)} keys, {len(rig.skeleton)} joints)")
    return 0


def cmd_pose(args) -> int:
    import numpy as np

    from ..engine.rotation import to_euler
    from ..rigs import open_rig

    rig = open_rig(args.rig)
    pose = rig.pose_at(args.handle)
    if args.degrees:
        angles = np.degrees(to_euler(pose.rotations, "ZXY"))
        joints = {j: [round(float(v), 3) for v in a] for j, a in zip(rig.skeleton.joints, angles)}
    else:
        joints = {j: np.round(r, 9).tolist() for j, r in zip(rig.skeleton.joints, pose.rotations)}
    out = {"handle": args.handle, "root": [round(float(v), 9) for v in pose.root], "rotations": joints}
    if rig.unconverged:
        out["unconverged"] = list(rig.unconverged)
    print(json.dumps(out))
    return 0


def cmd_new(args) -> int:
    from ..engine import characters
    from ..engine.rig import Rig

    try:
        sk = characters.load(args.character)
    except LookupError as err:
        raise PuppetError(str(err)) from None
    Rig(sk).save(args.out)
    print(f"wrote {args.out}")
    return 0


def cmd_retarget(args) -> int:
    from ..engine import characters
    from ..retarget import Retarget, read_joint_map, summary
    from ..rigs import open_rig

    rig = open_rig(args.rig)
    joint_map = None
    if args.map is not None:
        try:
            target = characters.load(args.to)
        except LookupError as err:
            raise PuppetError(str(err)) from None
        joint_map = read_joint_map(args.map, rig.skeleton, target)
        rt = Retarget(rig.skeleton, target, joint_map=joint_map)
    else:
        rt = Retarget.between(rig.skeleton, args.to, target_humanoid=args.humanoid)
    new, angles = rt.rig(rig, scale_handles=not args.no_scale)
    new.save(args.out)
    print(f"retargeted {len(new)} keys onto {args.to} by {rt.by}, {len(rt.pairs)} joints paired, "
          f"scale {rt.scale:.3f}{' (handles not scaled)' if args.no_scale else ''}")
    print(summary(angles))
    if rt.note():
        print(rt.note())
    if new.ik is not None:
        print(f"ik: effector {new.ik.effector}, chain {' > '.join(new.ik.chain)}")
    print(f"wrote {args.out}")
    return 0
