"""Driving the arm: a transform gizmo on the end effector, the gripper toggle, Reset, the variant.

Dragging the gizmo sets the session's absolute EE target; the control loop moves the arm towards it
through the same mink controller as every other action source (see :mod:`workbench.actions`). The
gizmo stays where it is dropped -- it is the target, and the arm shows how far it got. A watcher's
drag is undone by putting the gizmo back on the target for every tab. While a policy drives (the
session's driver) the gizmo is hidden, and it comes back where the arm is when the policy stops.
"""

from __future__ import annotations

import asyncio

import viser

from grmg.sim.variants import VARIANTS
from workbench.session import Session
from workbench.ui import Ui

GIZMO = "/teleop/target"


class TeleopPanel:
    def __init__(self, ui: Ui, session: Session) -> None:
        self.server = server = ui.server
        self.session = session
        self.arbiter = arbiter = ui.arbiter
        self.gizmo: viser.TransformControlsHandle | None = None
        self.gripper = server.gui.add_button("Close gripper", icon=viser.Icon.HAND_STOP)
        self.gripper.on_click(arbiter.command(lambda _: self._toggle_gripper()))
        self.reset = server.gui.add_button("Reset (new seed)", icon=viser.Icon.REFRESH)
        self.reset.on_click(arbiter.command(lambda _: session.reset()))
        self.variant = server.gui.add_dropdown("Scene variant", tuple(VARIANTS), initial_value=session.variant)
        arbiter.input(self.variant, session.set_variant)
        self.seed = server.gui.add_markdown("")
        session.driver_listeners.append(self._driven)

    def attach(self) -> None:
        """Create the gizmo on the current target: at start, and after the 3D scene was rebuilt (which
        removed every scene node, the old gizmo too)."""
        pos, quat = self.session.target
        self.gizmo = self.server.scene.add_transform_controls(
            GIZMO, scale=0.12, line_width=3.0, depth_test=False, position=tuple(pos), wxyz=tuple(quat)
        )
        self.gizmo.on_update(self._dragged)
        self.sync()

    def sync(self) -> None:
        """Show the session's target, gripper command, variant and seed (after a reset)."""
        pos, quat = self.session.target
        if self.gizmo is not None:
            self.gizmo.position, self.gizmo.wxyz = tuple(pos), tuple(quat)
        self._show_gripper()
        self.variant.value = self.session.variant
        self.seed.content = f"Variant {self.session.variant}, seed {self.session.seed}"

    def _driven(self, driving: bool) -> None:
        """A policy took the arm (nothing to drag: the target follows it) or gave it back (the gizmo
        starts where the arm is)."""
        if not driving:
            self.sync()
        if self.gizmo is not None:
            self.gizmo.visible = not driving

    async def _dragged(self, event: viser.TransformControlsEvent) -> None:
        # async: viser awaits it on its event loop, so drag updates are applied in order.
        gizmo = event.target
        if self.arbiter.allows(event):
            self.session.set_target(gizmo.position, gizmo.wxyz)
        else:
            # After this callback viser forwards the watcher's pose to the other tabs, and that message
            # would replace a reset queued now; so put the gizmo back right after, for every tab.
            asyncio.get_running_loop().call_soon(self._put_back, gizmo)

    def _put_back(self, gizmo: viser.TransformControlsHandle) -> None:
        pos, quat = self.session.target
        gizmo.position, gizmo.wxyz = tuple(pos), tuple(quat)

    def _toggle_gripper(self) -> None:
        self.session.set_gripper(self.session.gripper < 0.5)
        self._show_gripper()

    def _show_gripper(self) -> None:
        self.gripper.label = "Close gripper" if self.session.gripper > 0.5 else "Open gripper"
