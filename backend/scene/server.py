"""The viser scene server: the 3D view of tracks, drives, GP bands and evaluations.

It runs in its own process (`drivelab serve` starts it, `backend/scene/process.py`), so it
never takes the API's interpreter. A background thread follows the `scene` events that
pages write (`POST /api/scene/selection`) and loads each choice from the database; the GUI
replays one drive with play, pause, speed and a scrub slider, the camera can follow the car,
and a panel shows s, D, V, steering and torque beside the human band's values at that s.

Run alone: `python -m backend.scene.server --db sqlite:///... --port 8001`.
"""

from __future__ import annotations

import argparse
import threading
import time
from typing import Any

import numpy as np
import viser
from sqlalchemy import func, select

from backend.scene import content, loader
from db.engine import Database
from db.models import Event

SCENE_TOPIC = "scene"  # the events the API writes (backend/routes/scene.py)
POLL_S = 0.5
REPLAY_HZ = 20.0
SPEEDS = ("0.5x", "1x", "2x", "4x", "8x")
CHASE_BACK_M = 25.0
CHASE_UP_M = 12.0


class SceneServer:
    def __init__(self, db: Database, host: str = "127.0.0.1", port: int = 0) -> None:
        self.db = db
        self.server = viser.ViserServer(host=host, port=port, label="drivelab", verbose=False)
        self.server.scene.set_up_direction("+z")
        self.data: loader.SceneData | None = None
        self.frame: content.Frame | None = None
        self.handles: dict[str, Any] = {}
        self.replay: dict[str, np.ndarray] | None = None
        self.connected = 0
        self.loaded_event = 0
        self.error = ""
        self._lock = threading.RLock()
        self._stop = threading.Event()
        self._place: tuple[str, str, int | None] | None = None
        self._track: Any = None
        self.server.on_client_connect(self._on_connect)
        self.server.on_client_disconnect(self._on_disconnect)
        self._build_gui()
        self.car, self.car_body = content.add_car(self.server.scene)
        self.car.visible = False
        self._threads = [
            threading.Thread(target=self._follow, name="scene-follow", daemon=True),
            threading.Thread(target=self._play, name="scene-replay", daemon=True),
        ]

    @property
    def port(self) -> int:
        return int(self.server.get_port())

    def start(self) -> SceneServer:
        for t in self._threads:
            t.start()
        return self

    def stop(self) -> None:
        self._stop.set()
        for t in self._threads:
            if t.is_alive():
                t.join(timeout=2.0)
        self.server.stop()

    # -- GUI --------------------------------------------------------------------------------
    def _build_gui(self) -> None:
        gui = self.server.gui
        self.title = gui.add_markdown("**drivelab** · choose a run, an evaluation or a drive")
        self.drive_pick = gui.add_dropdown("Drive", ("(none)",), initial_value="(none)")
        self.play_btn = gui.add_button("Play")
        self.pause_btn = gui.add_button("Pause")
        self.speed = gui.add_dropdown("Speed", SPEEDS, initial_value="1x")
        self.scrub = gui.add_slider("Time (s)", min=0.0, max=1.0, step=0.1, initial_value=0.0)
        self.follow = gui.add_checkbox("Camera follows the car", initial_value=True)
        self.panel = gui.add_markdown("")
        self.viewers = gui.add_markdown("viewers: 0")
        self.playing = False
        self.drive_pick.on_update(lambda _e: self._pick(self.drive_pick.value))
        self.play_btn.on_click(lambda _e: self._set_playing(True))
        self.pause_btn.on_click(lambda _e: self._set_playing(False))
        self.scrub.on_update(lambda _e: self._show_at(float(self.scrub.value)))

    def _set_playing(self, on: bool) -> None:
        self.playing = on and self.replay is not None

    def _on_connect(self, client: viser.ClientHandle) -> None:
        self.connected += 1
        self.viewers.content = f"viewers: {len(self.server.get_clients())}"
        if self.frame is not None and self.replay is not None:
            self._aim(client, self.car.position, float(self.replay["heading_rad"][0]))

    def _on_disconnect(self, _client: viser.ClientHandle) -> None:
        self.viewers.content = f"viewers: {len(self.server.get_clients())}"

    # -- loading ------------------------------------------------------------------------------
    def _follow(self) -> None:
        """Follow the scene events; show the newest selection (older ones are skipped)."""
        while not self._stop.is_set():
            try:
                with self.db.read() as s:
                    newest = s.scalar(select(func.max(Event.id)).where(Event.topic == SCENE_TOPIC))
                    data = (
                        s.scalar(select(Event.data).where(Event.id == newest)) if newest else None
                    )
                if newest and newest > self.loaded_event and data:
                    self.loaded_event = int(newest)
                    self.show(str(data.get("kind")), int(data.get("id", 0)))
            except Exception as exc:  # the view must outlive a bad row or a locked database
                self.error = f"{type(exc).__name__}: {exc}"
            self._stop.wait(POLL_S)

    def show(self, kind: str, obj_id: int) -> None:
        """Load a selection and draw it (replacing what was shown)."""
        try:
            data = loader.load(self.db, kind, obj_id)
        except LookupError as exc:
            self.title.content = f"**drivelab** · {exc}"
            return
        self.set_data(data)

    def set_data(self, data: loader.SceneData) -> None:
        from workers.sim import get_layout, get_track

        with self._lock, self.server.atomic():
            self.playing = False
            place = (data.track, data.layout, data.layout_seed)
            if place != self._place:
                for h in self.handles.pop("road", {}).values():
                    for one in h if isinstance(h, list) else [h]:
                        one.remove()
                track = get_track(data.track)
                self._track = track
                self.frame = content.frame_of(track)
                layout = get_layout(data.layout, track, data.layout_seed)
                self.handles["road"] = content.add_road(
                    self.server.scene, track, layout, self.frame
                )
                self._place = place
            assert self.frame is not None
            for h in self.handles.pop("traj", []):
                h.remove()
            if "band" in self.handles:
                self.handles.pop("band").remove()
            trajs = []
            for k, (_label, group, rec) in enumerate(data.drives):
                trajs.append(
                    content.add_trajectory(
                        self.server.scene,
                        str(k),
                        rec["x_m"],
                        rec["y_m"],
                        rec["V_kmh"],
                        self.frame,
                        group,
                    )
                )
            self.handles["traj"] = trajs
            if data.band is not None:
                self.handles["band"] = content.add_band(
                    self.server.scene,
                    self._track,
                    data.band.stations_m,
                    data.band.d_lower_m,
                    data.band.d_upper_m,
                    self.frame,
                )
            self.data = data
            band = f" · band: {data.band.name}" if data.band else ""
            where = f"{data.track}/{data.layout}"
            self.title.content = f"**{data.title}**  \n{where} · {len(data.drives)} drive(s){band}"
            labels = tuple(label for label, _g, _r in data.drives) or ("(none)",)
            self.drive_pick.options = labels
            self.drive_pick.value = labels[0]
            self._pick(labels[0])

    def _pick(self, label: str) -> None:
        data = self.data
        rec = next((r for lab, _g, r in (data.drives if data else []) if lab == label), None)
        with self._lock:
            self.playing = False
            if rec is None:
                self.replay = None
                self.car.visible = False
                return
            self.replay = {c: np.asarray(rec[c]) for c in rec.samples}
            duration = float(self.replay["t_s"][-1]) if len(rec) else 0.0
            self.scrub.max = max(duration, 0.1)
            self.scrub.value = 0.0
            self.car.visible = True
            self._show_at(0.0)

    # -- replay ------------------------------------------------------------------------------
    def state_at(self, t_s: float) -> dict[str, float]:
        """The replayed drive's values at time t (linear between 10 Hz samples)."""
        r = self.replay
        assert r is not None
        t = r["t_s"]
        out = {c: float(np.interp(t_s, t, r[c])) for c in ("s_m", "D_m", "V_kmh", "x_m", "y_m")}
        i = int(np.clip(np.searchsorted(t, t_s), 0, len(t) - 1))
        out["steering"], out["torque"] = float(r["steering"][i]), float(r["torque"][i])
        h = np.unwrap(r["heading_rad"])
        out["heading_rad"] = float(np.interp(t_s, t, h))
        return out

    def _show_at(self, t_s: float) -> None:
        if self.replay is None or self.frame is None or len(self.replay["t_s"]) == 0:
            return
        st = self.state_at(t_s)
        content.place_car(self.car, st["x_m"], st["y_m"], st["heading_rad"], self.frame)
        lines = [
            f"t {t_s:6.1f} s · s {st['s_m']:7.1f} m",
            f"D {st['D_m']:+5.2f} m · V {st['V_kmh']:5.1f} km/h",
            f"steering {st['steering']:+.2f} · torque {st['torque']:+.2f}",
        ]
        band = self.data.band if self.data else None
        if band is not None and self._track is not None:
            b = band.at(st["s_m"] % self._track.length_m)
            lines.append(f"human 99 % D [{b['D_lo']:+.2f}, {b['D_hi']:+.2f}] m")
            if "V_lo" in b:
                lines.append(f"human 99 % V [{b['V_lo']:.1f}, {b['V_hi']:.1f}] km/h")
        self.panel.content = "  \n".join(lines)
        if self.follow.value:
            for client in self.server.get_clients().values():
                self._aim(client, self.car.position, st["heading_rad"])

    def _aim(self, client: viser.ClientHandle, pos: np.ndarray, heading: float) -> None:
        c, s = np.cos(heading), np.sin(heading)
        p = np.asarray(pos, dtype=np.float64)
        with client.atomic():
            client.camera.up_direction = (0.0, 0.0, 1.0)
            client.camera.position = (p[0] - c * CHASE_BACK_M, p[1] - s * CHASE_BACK_M, CHASE_UP_M)
            client.camera.look_at = (p[0] + c * 10.0, p[1] + s * 10.0, 0.0)

    def _play(self) -> None:
        dt = 1.0 / REPLAY_HZ
        while not self._stop.is_set():
            time.sleep(dt)
            if not self.playing or self.replay is None:
                continue
            factor = float(self.speed.value.rstrip("x"))
            t = float(self.scrub.value) + dt * factor
            if t >= float(self.scrub.max):
                t, self.playing = float(self.scrub.max), False
            with self._lock:
                self.scrub.value = round(t, 2)


def serve(db_url: str, host: str, port: int, ready: Any = None) -> None:
    """Run until stopped (the child process of `drivelab serve`); reports the bound port."""
    from db import open_database

    db = open_database(db_url, migrate=False)
    scene = SceneServer(db, host, port).start()
    if ready is not None:
        ready.put(scene.port)
    stop = threading.Event()
    try:
        import signal

        signal.signal(signal.SIGTERM, lambda *_: stop.set())
        while not stop.wait(1.0):
            pass
    except KeyboardInterrupt:
        pass
    finally:
        scene.stop()
        db.dispose()


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--db", required=True, help="SQLAlchemy URL of the drivelab database")
    p.add_argument("--host", default="127.0.0.1")
    p.add_argument("--port", type=int, default=8001)
    a = p.parse_args()
    print(f"scene server on http://{a.host}:{a.port}/")
    serve(a.db, a.host, a.port)


if __name__ == "__main__":
    main()
