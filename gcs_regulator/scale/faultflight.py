"""One fault flight on a running SITL: ``fly`` from the ground as a child process, the vehicle
watched on a second link, one fault injected once the mission's chosen segment runs, the
vehicle watched until it has stayed disarmed or the watch ends (:mod:`.faults` judges the row).

The second link: ArduCopter's SERIAL1 (TCP 5762 + 10 i), asked for LOCAL_POSITION_NED and
SIMSTATE (the simulator's truth); PX4 SIH's display link (UDP 19450 + i → 19410 + i), which
streams HIL_STATE_QUATERNION (the truth) and is asked for LOCAL_POSITION_NED with
``px4-mavlink stream``.  The watcher sends no HEARTBEAT of its own (a GCS heartbeat would hold
off the stacks' link-loss failsafes); with ``station`` it stands for a QGroundControl-like
station beside ``fly``: a GCS HEARTBEAT from system 255 every second, throughout.

``link-cut``: ``fly`` talks to the vehicle through a relay in this process (TCP for ArduCopter,
UDP for PX4), closed at the fault.
"""

from __future__ import annotations

import os
import select
import signal
import socket
import subprocess
import sys
import threading
import time

from ..link.mavlink import connect, mavlink, param_to_wire
from ..link.profiles import PROFILES
from . import faults

#: the watcher's own system id (neither fly's 250 nor a ground station's 255)
WATCH_SYSID = 248
#: the QGroundControl-like station's system id beside fly
STATION_SYSID = 255
#: how long fly may take to reach the fault's segment (s of wall time)
REACH_TIMEOUT_S = 240.0


def watch_url(stack: str, index: int) -> str:
    return {"ardupilot": f"tcp:127.0.0.1:{5762 + 10 * index}", "px4": f"udpin:127.0.0.1:{19410 + index}"}[
        stack
    ]


class Watcher(threading.Thread):
    """The second link: modes, the estimate, the truth and the simulator's reports, each on the
    vehicle's clock (the newest ``time_boot_ms`` heard)."""

    def __init__(self, stack: str, index: int, station: bool, system_id: int = 1) -> None:
        super().__init__(daemon=True)
        self.stack, self.station, self.system_id = stack, station, system_id
        self.profile = PROFILES[stack]()
        self.conn = connect(watch_url(stack, index), WATCH_SYSID, 191)
        self.watched = {"modes": [], "truth": [], "position": [], "hits": [], "texts": []}
        self.vehicle_s = 0.0
        self.stop = threading.Event()
        self.lock = threading.Lock()

    def run(self) -> None:
        next_ask = next_hb = 0.0
        while not self.stop.is_set():
            now = time.monotonic()
            if now >= next_ask:
                self._ask()
                next_ask = now + 5.0
            if self.station and now >= next_hb:
                with self.lock:
                    self.conn.mav.srcSystem, self.conn.mav.srcComponent = STATION_SYSID, 190
                    self.conn.mav.heartbeat_send(mavlink.MAV_TYPE_GCS, mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 0)
                    self.conn.mav.srcSystem, self.conn.mav.srcComponent = WATCH_SYSID, 191
                next_hb = now + 1.0
            try:
                m = self.conn.recv_match(blocking=True, timeout=0.1)
            except (OSError, ConnectionError):
                time.sleep(0.1)
                continue
            if m is not None and m.get_srcSystem() == self.system_id and m.get_srcComponent() == 1:
                self._take(m)

    def _ask(self) -> None:
        if self.stack != "ardupilot":
            return
        with self.lock:
            for msg_id, hz in (
                (mavlink.MAVLINK_MSG_ID_LOCAL_POSITION_NED, 20),
                (mavlink.MAVLINK_MSG_ID_SIMSTATE, 20),
            ):
                interval = (msg_id, 1e6 / hz, 0, 0, 0, 0, 0)
                self.conn.mav.command_long_send(
                    self.system_id, 1, mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, 0, *interval
                )

    def _take(self, m) -> None:
        kind = m.get_type()
        with self.lock:
            w = self.watched
            if kind == "LOCAL_POSITION_NED":
                self.vehicle_s = max(self.vehicle_s, m.time_boot_ms / 1e3)
                w["position"].append((self.vehicle_s, m.x, m.y, m.z, m.vz))
            elif kind == "HEARTBEAT":
                armed = bool(m.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED)
                w["modes"].append((self.vehicle_s, self.profile.mode_name(m), armed))
            elif kind == "SIMSTATE":
                w["truth"].append((self.vehicle_s, m.lat / 1e7, m.lng / 1e7, None, None))
            elif kind == "HIL_STATE_QUATERNION":  # PX4 leaves its time_usec 0
                w["truth"].append((self.vehicle_s, m.lat / 1e7, m.lon / 1e7, m.alt / 1e3, m.vz / 100.0))
            elif kind == "STATUSTEXT":
                w["texts"].append((self.vehicle_s, m.text))
                if m.text.startswith("SIM Hit ground at "):
                    try:
                        w["hits"].append((self.vehicle_s, float(m.text.split(" at ")[1].split()[0])))
                    except (IndexError, ValueError):
                        pass

    def now_s(self) -> float:
        with self.lock:
            return self.vehicle_s

    def disarmed_since(self) -> float | None:
        """Vehicle time since which every HEARTBEAT says disarmed (None: armed now)."""
        with self.lock:
            since = None
            for t, _, armed in reversed(self.watched["modes"]):
                if armed:
                    break
                since = t
            return since

    def param_set(self, name: str, value: float, integer: bool = False) -> None:
        kind = mavlink.MAV_PARAM_TYPE_INT32 if integer else mavlink.MAV_PARAM_TYPE_REAL32
        wire = param_to_wire(value, kind, bytewise=self.stack == "px4")
        with self.lock:
            self.conn.mav.param_set_send(self.system_id, 1, name.encode(), wire, kind)

    def close(self) -> None:
        self.stop.set()
        self.join(2.0)
        self.conn.close()


class Relay(threading.Thread):
    """``fly`` ↔ the vehicle through this process, so that the link can be cut.  ArduCopter:
    a TCP listener fly connects to, joined to the SITL's port; PX4: the offboard UDP port PX4
    sends to, joined to a UDP port fly listens on."""

    def __init__(self, vehicle_url: str) -> None:
        super().__init__(daemon=True)
        kind, host, port = vehicle_url.split(":")
        self.kind, self.vehicle = kind, (host, int(port))
        self.socks: list[socket.socket] = []
        self.cut = threading.Event()
        if kind == "tcp":
            self.listener = socket.create_server(("127.0.0.1", 0))
            self.url = f"tcp:127.0.0.1:{self.listener.getsockname()[1]}"
        else:  # udpin: PX4 sends to this port; fly listens on a new one
            self.from_vehicle = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
            self.from_vehicle.bind(self.vehicle)
            self.to_fly = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
            self.to_fly.bind(("127.0.0.1", 0))
            probe = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
            probe.bind(("127.0.0.1", 0))
            self.fly_addr = probe.getsockname()
            probe.close()
            self.url = f"udpin:127.0.0.1:{self.fly_addr[1]}"
            self.socks = [self.from_vehicle, self.to_fly]

    def run(self) -> None:
        try:
            self._tcp() if self.kind == "tcp" else self._udp()
        except OSError:
            pass

    def _tcp(self) -> None:
        self.listener.settimeout(0.5)
        while not self.cut.is_set():
            try:
                fly, _ = self.listener.accept()
                break
            except TimeoutError:
                continue
        else:
            return
        vehicle = socket.create_connection(self.vehicle, timeout=5.0)
        self.socks = [fly, vehicle]
        peer = {fly: vehicle, vehicle: fly}
        while not self.cut.is_set():
            ready, _, _ = select.select(self.socks, [], [], 0.2)
            for s in ready:
                data = s.recv(65536)
                if not data:
                    return
                peer[s].sendall(data)

    def _udp(self) -> None:
        vehicle_src = None
        while not self.cut.is_set():
            ready, _, _ = select.select(self.socks, [], [], 0.2)
            for s in ready:
                data, addr = s.recvfrom(65536)
                if s is self.from_vehicle:
                    vehicle_src = addr
                    self.to_fly.sendto(data, self.fly_addr)
                elif vehicle_src is not None:
                    self.from_vehicle.sendto(data, vehicle_src)

    def close(self) -> None:
        """Cut the link: every socket closed, nothing more carried either way."""
        self.cut.set()
        for s in self.socks + ([self.listener] if self.kind == "tcp" else []):
            try:
                s.close()
            except OSError:
                pass


def prepare_watch_link(stack: str, binary: str, index: int, folder: str) -> None:
    """PX4: the display link also streams the estimate (the truth it streams already)."""
    if stack != "px4":
        return
    tool = os.path.join(os.path.dirname(binary), "px4-mavlink")
    for stream, hz in (("LOCAL_POSITION_NED", 20), ("HIL_STATE_QUATERNION", 25)):
        subprocess.run(
            [tool, "--instance", str(index), "stream", "-u", str(19450 + index), "-s", stream, "-r", str(hz)],
            cwd=os.path.join(folder, "rootfs"), capture_output=True, timeout=10, check=False,
        )  # fmt: skip


def inject(kind: str, stack: str, fly: subprocess.Popen, watcher: Watcher, relay: Relay | None) -> None:
    """The fault, now."""
    if kind in ("sigkill", "sigint", "sigstop"):
        os.kill(
            fly.pid, {"sigkill": signal.SIGKILL, "sigint": signal.SIGINT, "sigstop": signal.SIGSTOP}[kind]
        )
    elif kind == "link-cut":
        relay.close()
    elif kind == "gps-loss" and stack == "ardupilot":
        watcher.param_set("SIM_GPS1_ENABLE", 0)
    elif kind == "gps-loss":  # PX4 SIH: its simulated receiver reports no fix (SensorGpsSim)
        watcher.param_set("SIM_GPS_USED", 0, integer=True)
    elif kind == "wind":
        watcher.param_set("SIM_WIND_T", 1)
        watcher.param_set("SIM_WIND_DIR", 90)
        watcher.param_set("SIM_WIND_SPD", 15)
    else:
        raise ValueError(f"fault {kind!r} cannot be injected on {stack}")


def fly_with_fault(cmd: list[str], inst, binary: str, fault: dict, speedup: float, preexec_fn) -> dict:
    """Fly ``cmd`` (fly's command line without ``--connect``) on ``inst`` with ``fault``
    (``kind``, ``segment``, ``station``); the row's measurements and fly's outcome."""
    kind, segment = fault["kind"], int(fault["segment"])
    prepare_watch_link(inst.stack, binary, inst.index, inst.folder)
    watcher = Watcher(inst.stack, inst.index, bool(fault.get("station")), inst.system_id)
    watcher.start()
    relay = Relay(inst.url) if kind == "link-cut" else None
    if relay is not None:
        relay.start()
    url = relay.url if relay is not None else inst.url
    fly = subprocess.Popen(
        [*cmd, "--connect", url], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
        preexec_fn=preexec_fn,
    )  # fmt: skip
    fired, fault_t = threading.Event(), [None]
    tail: list[str] = []

    def read_err() -> None:
        for line in fly.stderr:
            tail[:] = (tail + [line.rstrip()])[-20:]
            if not fired.is_set() and line.startswith("fly: mission ") and f" seg {segment}/" in line:
                fault_t[0] = watcher.now_s()
                inject(kind, inst.stack, fly, watcher, relay)
                fired.set()

    reader = threading.Thread(target=read_err, daemon=True)
    reader.start()
    chunks: list[str] = []  # fly's stdout (its --json summary), read from the start: never a full pipe
    out_reader = threading.Thread(target=lambda: chunks.append(fly.stdout.read()), daemon=True)
    out_reader.start()
    try:
        end = time.monotonic() + REACH_TIMEOUT_S
        while not fired.is_set() and fly.poll() is None and time.monotonic() < end:
            time.sleep(0.05)
        if fired.is_set():
            _watch(watcher, fault_t[0], kind, speedup)
    finally:
        if kind == "sigstop" and fly.poll() is None:
            os.kill(fly.pid, signal.SIGKILL)
        try:
            fly.wait(timeout=60)
        except subprocess.TimeoutExpired:
            fly.kill()
            fly.wait()
        out_reader.join(10.0)
        reader.join(10.0)
        watcher.close()
        if relay is not None:
            relay.close()
    with watcher.lock:
        watched = {k: list(v) for k, v in watcher.watched.items()}
    safe = {name for name, _ in watcher.profile.safe_modes.values()}
    row = faults.measure(watched, inst.stack, fault_t[0], safe)
    import json

    out = "".join(chunks)
    try:
        summary = json.loads(out) if out.strip().startswith("{") else None
    except json.JSONDecodeError:
        summary = None
    row["fly_exit_code"] = fly.returncode
    aborted = (summary or {}).get("aborted")
    row["fly_reason"] = aborted if isinstance(aborted, str) else (summary or {}).get("reason") or ""
    row["reason"] = "" if fired.is_set() else f"fly never reached segment {segment}: " + " | ".join(tail[-3:])
    return row


def _watch(watcher: Watcher, fault_t: float, kind: str, speedup: float) -> None:
    """Until the vehicle has stayed disarmed :data:`faults.DISARMED_HOLD_S`, or the watch's
    vehicle time is over (a wall-time bound too, should the vehicle's clock stop)."""
    wall_end = time.monotonic() + faults.WATCH_S / max(speedup, 1e-3) + 30.0
    while time.monotonic() < wall_end:
        now = watcher.now_s()
        since = watcher.disarmed_since()
        if since is not None and since > fault_t and now - since >= faults.DISARMED_HOLD_S:
            return
        if now - fault_t >= faults.WATCH_S:
            return
        time.sleep(0.1)


if __name__ == "__main__":  # pragma: no cover
    sys.exit("run through `gcs-regulator campaign --fault`")
