"""The source's PH outputs: its frames on ph/joints and, after each due one, the PH's TF tree on ph/tf (the left
PH's on ph/left/joints and ph/left/tf)."""

from __future__ import annotations

from shared.models.hands import HandKinematics
from shared.nodes.source import PHTransforms
from shared.runtime.service import ServiceContext
from shared.wire.messages import HandJoints
from shared.wire.transport.channels import Outlet
from shared.wire.transport.keys import ph


class PHOut:
    """`put(frame)` publishes a PH frame (reliable: the recorder and the metrics see every one), then, at most
    50 times a second, the PH's link transforms (`PHTransforms`; latest value, as the simulators' trees: dropped
    rather than queued, so a congested viewer's link can never hold the frames' loop in a put). `side`: the PH's
    (its keys, `keys.ph`)."""

    def __init__(self, ctx: ServiceContext, hand: HandKinematics, side: str = "right"):
        self.frames = Outlet(ctx.session, ctx.keys.key(ph(side, "joints")), ctx.name, latest_value=False)
        self.tf = Outlet(ctx.session, ctx.keys.key(ph(side, "tf")), ctx.name, latest_value=True)
        self.transforms = PHTransforms(hand)
        self.stamper = self.frames.stamper
        ctx.counters["tf_published" if side == "right" else f"tf_published_{side}"] = lambda: self.transforms.published

    def put(self, frame: HandJoints) -> None:
        self.frames.put(frame)  # the command path first; the tree uses the stamp this gave the frame
        tree = self.transforms.build(frame)
        if tree is not None:
            self.tf.put_raw(tree)
