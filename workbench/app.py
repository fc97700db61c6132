"""The workbench: one viser server, one simulated scene, and the panels around it.

``Workbench(config).start()`` opens the server and starts the control loop and the scene mirror;
``stop()`` saves a running recording (marked interrupted) and shuts everything down. ``serve()`` is
what `grmg workbench` runs: start, print the URL, wait for Ctrl+C.
"""

from __future__ import annotations

import threading

import numpy as np
import viser

from grmg.sim.env import TabletopEnv
from workbench.browser import EpisodeBrowser
from workbench.cameras import CameraPanel
from workbench.config import WorkbenchConfig
from workbench.control import ControlArbiter
from workbench.curation import CurationPanel
from workbench.policy_panel import PolicyPanel
from workbench.record_panel import RecordPanel
from workbench.replay import ReplayPlayer
from workbench.scene_view import SceneMirror
from workbench.server import start_server
from workbench.session import ControlLoop, Session, StepEvent
from workbench.status import StatusLine
from workbench.teleop import TeleopPanel
from workbench.ui import Ui
from workbench.upload import UploadPanel

# Where a new tab's camera starts: in front of the table, looking back at the arm.
VIEW_POSITION = np.array([1.35, -0.75, 0.75])
VIEW_LOOK_AT = np.array([0.45, 0.0, 0.12])


class Workbench:
    def __init__(self, config: WorkbenchConfig) -> None:
        self.config = config
        if config.recordings.exists() and not config.recordings.is_dir():
            raise NotADirectoryError(f"the recordings folder {config.recordings} is a file, not a folder")
        config.recordings.mkdir(parents=True, exist_ok=True)
        self.session = Session(config)
        self.server = start_server(config.host, config.port)
        self.server.gui.configure_theme(control_width="large", show_logo=False, show_share_button=False)
        self.server.scene.set_up_direction("+z")
        self.server.on_client_connect(self._place_camera)
        self.mirror = SceneMirror(self.server, config.control_hz, config.scene_hz)
        self._build_panels()
        self.loop = ControlLoop(self.session)
        self.session.scene_listeners.append(self._scene_changed)
        self.session.step_listeners.append(self._stepped)
        self.arbiter.holder_left.append(self._holder_left)
        self.loop.failure_listeners.append(lambda e: self.status.say(f"The simulation stopped: {e!r}. Restart it."))
        self._scene_changed(self.session.env)
        self.browser.refresh()
        self.curation.refresh_trash()
        self._stopped = threading.Event()

    def _build_panels(self) -> None:
        server, session, control = self.server, self.session, self.server.gui.add_folder("Control")
        self.arbiter = ControlArbiter(server, control)
        with control:
            self.status = StatusLine(server)
        ui = Ui(server, self.arbiter, self.status, self.config.recordings)
        with server.gui.add_folder("Cameras"):
            self.cameras = CameraPanel(server, self.config.image_size)
        with server.gui.add_folder("Teleop"):
            self.teleop = TeleopPanel(ui, session)
        with server.gui.add_folder("Record"):
            self.record = RecordPanel(ui, session)
        with server.gui.add_folder("Run policy", expand_by_default=False):
            self.policy = PolicyPanel(ui, session, self.config.policy, self.config.goalgen)
        self.player = ReplayPlayer(session, self.mirror, self.cameras)
        with server.gui.add_folder("Episodes", expand_by_default=False):
            self.browser = EpisodeBrowser(ui, self.player)
            self.curation = CurationPanel(ui, self.browser)
        with server.gui.add_folder("Upload video", expand_by_default=False):
            self.upload = UploadPanel(ui, self.config.image_size, self.browser)
        self.record.saved_listeners.append(lambda saved: self.browser.refresh())
        self.browser.selection_listeners.append(self._selection_changed)

    # ------------------------------------------------------------------ events
    def _place_camera(self, client: viser.ClientHandle) -> None:
        client.camera.position = VIEW_POSITION
        client.camera.look_at = VIEW_LOOK_AT

    def _scene_changed(self, env: TabletopEnv) -> None:
        rebuilt = self.mirror.model is not env.model
        self.mirror.set_model(env.model, env.data, env.light_on)
        if rebuilt:
            self.teleop.attach()
        self.teleop.sync()
        self.cameras.show(self.session.obs.images)

    def _stepped(self, event: StepEvent) -> None:
        self.mirror.on_step(event.xpos, event.xquat, event.light_on, event.started)
        self.cameras.show(event.obs.images)
        self.record.tick()

    def _selection_changed(self, entry: object) -> None:
        if self.teleop.gizmo is not None:
            self.teleop.gizmo.visible = entry is None  # no teleop while a replay shows

    def _holder_left(self, client_id: int) -> None:
        """The controlling tab closed: a running policy stops, a running recording is saved, marked interrupted."""
        self.policy.finish("stopped (the controlling tab closed)")
        self.record.finish_interrupted()

    # ------------------------------------------------------------------ lifecycle
    @property
    def url(self) -> str:
        return f"http://{self.config.host}:{self.server.get_port()}"

    def start(self) -> Workbench:
        self.mirror.start()
        self.loop.start()
        return self

    def stop(self) -> None:
        """Stop the loops; a running recording is saved as interrupted, never left broken."""
        if self._stopped.is_set():
            return
        self._stopped.set()
        self.policy.finish("stopped (the workbench is shutting down)")
        self.loop.stop()
        self.record.finish_interrupted()
        self.player.close()
        self.mirror.stop()
        self.arbiter.close()
        self.server.stop()

    def serve(self) -> None:
        """Run until Ctrl+C, or SIGTERM once ``grmg.signals.sigterm_as_interrupt`` is installed (what
        `grmg workbench` does)."""
        self.start()
        print(f"GR-MG workbench: open {self.url} in a browser (recordings in {self.config.recordings}/).")
        print("Press Ctrl+C to stop.", flush=True)
        try:
            self._stopped.wait()
        except KeyboardInterrupt:
            print("\nstopping...")
        finally:
            self.stop()
