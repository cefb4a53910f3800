"""The source's PH outputs, one side's: its frames on ph/joints (ph/left/joints) and, after each due one, the PH's
TF tree on ph/tf (ph/left/tf)."""

from __future__ import annotations

from shared.models.hands import HandKinematics
from shared.nodes.source import PHTransforms
from shared.runtime.service import ServiceContext
from shared.wire.messages import HandJoints
from shared.wire.transport.channels import Outlet
from shared.wire.transport.keys import ph


def published_counter(side: str) -> str:
    """The status counter of a side's PH frames published: `frames_published` for the right PH (the name it had
    before there were two sides), `frames_published_left` for the left."""
    return "frames_published" if side == "right" else f"frames_published_{side}"


class PHOut:
    """`put(frame)` publishes a PH frame (reliable: the recorder and the metrics see every one), then, at most
    50 times a second, the PH's link transforms (`PHTransforms`; latest value, as the simulators' trees: dropped
    rather than queued, so a congested viewer's link can never hold the frames' loop in a put). `side`: the PH's
    (its keys, `keys.ph`)."""

    def __init__(self, ctx: ServiceContext, hand: HandKinematics, side: str = "right"):
        self.frames = Outlet(ctx.session, ctx.keys.key(ph(side, "joints")), ctx.name, latest_value=False)
        self.tf = Outlet(ctx.session, ctx.keys.key(ph(side, "tf")), ctx.name, latest_value=True)
        self.transforms = PHTransforms(hand, side=side)
        self.stamper = self.frames.stamper
        # The right PH's counters keep their names; the left's carry its side.
        suffix = "" if side == "right" else f"_{side}"
        ctx.counters[f"tf_published{suffix}"] = lambda: self.transforms.published

    def published(self) -> int:
        """The frames put so far."""
        return self.stamper.seq

    def put(self, frame: HandJoints) -> None:
        self.frames.put(frame)  # the command path first; the tree uses the stamp this gave the frame
        tree = self.transforms.build(frame)
        if tree is not None:
            self.tf.put_raw(tree)
