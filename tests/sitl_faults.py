"""One fault on a real SITL, measured from a second link (docs/safety.md's table).

Run inside a loopback-only network namespace (``unshare -n``) beside the SITL, with ``SITL_URL``
naming the SITL's first link::

    python tests/sitl_faults.py --stack ardupilot --fault sigkill --out result.json -- \\
        missions/square.toml --vehicle missions/vehicles/arducopter_sitl.toml

It flies ``gcs-regulator fly MISSION --connect $SITL_URL --autopilot STACK --set-params`` from the
ground, watches the vehicle on the stack's second link (ArduCopter tcp:127.0.0.1:5762, PX4
udpin:127.0.0.1:14550), and once the mission's second segment runs injects the fault: a signal
to ``fly`` (sigkill, sigint, sigterm), a GPS loss (ArduPilot SIM_GPS1_ENABLE 0; PX4 SIH
SIM_GPS_USED 0 — v1.16's MAV_CMD_INJECT_FAILURE reaches only the Gazebo bridge), or a wind beyond the vehicle's authority
(ArduPilot SIM_WIND_SPD 15 with SIM_WIND_T 1).  It then watches for ``--watch`` s and writes:
the time from the fault to the first HEARTBEAT in a safe mode, the horizontal drift from the
position at the fault to where the vehicle ends, the largest descent speed below 1 m, and the
final state.  ``python tests/sitl_faults.py --truth RESULT.json SITL_LOG`` adds a lost GPS's drift
in the simulator's truth (the estimate then dead-reckons) from the SITL's own log (an ArduCopter
``.BIN``, a PX4 ``.ulg``); ``python tests/sitl_faults.py --table RESULT.json...`` prints
docs/safety.md's table.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import signal
import subprocess
import sys
import threading
import time

from pymavlink import mavutil

from gcs_regulator.link.mavlink import param_to_wire

SAFE = {
    "ardupilot": {"LAND", "RTL", "BRAKE"},
    "px4": {"AUTO.LAND", "AUTO.RTL", "AUTO.LOITER"},
}
WATCH_URL = {"ardupilot": "tcp:127.0.0.1:5762", "px4": "udpin:127.0.0.1:14550"}


def mode_name(stack: str, hb) -> str:
    if stack == "px4":
        main, sub = (hb.custom_mode >> 16) & 0xFF, (hb.custom_mode >> 24) & 0xFF
        return {6: "OFFBOARD", 3: "POSCTL", 2: "ALTCTL"}.get(
            main,
            {(4, 3): "AUTO.LOITER", (4, 5): "AUTO.RTL", (4, 6): "AUTO.LAND", (4, 2): "AUTO.TAKEOFF"}.get(
                (main, sub), f"{main}.{sub}"
            ),
        )
    return mavutil.mode_mapping_acm.get(hb.custom_mode, str(hb.custom_mode))


class Watcher(threading.Thread):
    """The second link: every HEARTBEAT's mode and armed flag, every position, every STATUSTEXT."""

    def __init__(self, stack: str) -> None:
        super().__init__(daemon=True)
        self.stack = stack
        self.conn = mavutil.mavlink_connection(WATCH_URL[stack], source_system=250, source_component=191)
        self.events: list[tuple[float, str, object]] = []
        self.stop = threading.Event()
        self.lock = threading.Lock()

    def run(self) -> None:
        # ArduPilot streams on its second port once asked; its GCS failsafe counts only system 255's
        # heartbeats, and PX4's datalink loss any GCS's: this link sends none, only listens
        last_req = 0.0
        while not self.stop.is_set():
            if self.stack == "ardupilot" and time.monotonic() - last_req > 5.0:
                self.conn.mav.request_data_stream_send(1, 1, mavutil.mavlink.MAV_DATA_STREAM_ALL, 10, 1)
                last_req = time.monotonic()
            m = self.conn.recv_match(blocking=True, timeout=0.2)
            if m is None or m.get_srcSystem() != 1 or m.get_srcComponent() != 1:
                continue
            t = time.monotonic()
            kind = m.get_type()
            with self.lock:
                if kind == "HEARTBEAT":
                    armed = bool(m.base_mode & mavutil.mavlink.MAV_MODE_FLAG_SAFETY_ARMED)
                    self.events.append((t, "mode", (mode_name(self.stack, m), armed)))
                elif kind == "LOCAL_POSITION_NED":
                    self.events.append((t, "pos", (m.x, m.y, m.z, m.vz)))
                elif kind == "STATUSTEXT":
                    self.events.append((t, "text", m.text))

    def last(self, kind: str):
        with self.lock:
            for t, k, v in reversed(self.events):
                if k == kind:
                    return t, v
        return None, None

    def param_set(self, name: str, value: float, integer: bool = False) -> None:
        """PARAM_SET; PX4 takes an integer parameter only as INT32, its bytes in the float."""
        kind = mavutil.mavlink.MAV_PARAM_TYPE_INT32 if integer else mavutil.mavlink.MAV_PARAM_TYPE_REAL32
        wire = param_to_wire(value, kind, bytewise=self.stack == "px4")
        self.conn.mav.param_set_send(1, 1, name.encode(), wire, kind)


def inject(w: Watcher, stack: str, fault: str, fly: subprocess.Popen) -> None:
    if fault in ("sigkill", "sigint", "sigterm"):
        os.kill(
            fly.pid, {"sigkill": signal.SIGKILL, "sigint": signal.SIGINT, "sigterm": signal.SIGTERM}[fault]
        )
    elif fault == "gps" and stack == "ardupilot":
        w.param_set("SIM_GPS1_ENABLE", 0)
    elif fault == "gps":  # PX4 SIH: its simulated receiver has no fix below 4 satellites (SensorGpsSim)
        w.param_set("SIM_GPS_USED", 0, integer=True)
    elif fault == "wind":
        w.param_set("SIM_WIND_T", 1)
        w.param_set("SIM_WIND_DIR", 90)
        w.param_set("SIM_WIND_SPD", 15)
    else:
        raise SystemExit(f"unknown fault {fault}")


def truth_drift(log_path: str) -> dict:
    """A lost GPS in the simulator's truth: the horizontal drift from the fault (the SIM_GPS1_ENABLE
    / SIM_GPS_USED change in the SITL's own log) to the disarm, and the speed at the first
    hand-over to a land.  An ArduCopter .BIN (its SIM records) or a PX4 SIH .ulg
    (vehicle_local_position_groundtruth)."""
    import numpy as np

    if log_path.lower().endswith(".ulg"):
        from pyulog import ULog

        u = ULog(log_path)
        gt = u.get_dataset("vehicle_local_position_groundtruth").data
        t, p = gt["timestamp"] / 1e6, np.column_stack([gt["x"], gt["y"]])
        t0 = [c for c in u.changed_parameters if c[1] == "SIM_GPS_USED"][-1][0] / 1e6
        vs = u.get_dataset("vehicle_status").data
        after = vs["timestamp"] / 1e6 > t0
        disarm = vs["timestamp"][after & (vs["arming_state"] == 1)]
        te = disarm[0] / 1e6 if disarm.size else t[-1]
        land = vs["timestamp"][after & np.isin(vs["nav_state"], (12, 18))]  # DESCEND, AUTO_LAND
        tl = land[0] / 1e6 if land.size else None
    else:
        from gcs_regulator.replay.truth import read_sitl_truth

        t, p3 = read_sitl_truth(log_path)
        p = p3[:, :2]
        m = mavutil.mavlink_connection(log_path)
        t0 = tl = te = None
        while (r := m.recv_match(type=["PARM", "MODE", "EV"])) is not None:
            d = r.to_dict()
            if r.get_type() == "PARM" and d["Name"] == "SIM_GPS1_ENABLE" and d["Value"] == 0 and t0 is None:
                t0 = d["TimeUS"] / 1e6
            elif r.get_type() == "MODE" and t0 is not None and tl is None and d["Mode"] == 9:  # LAND
                tl = d["TimeUS"] / 1e6
            elif r.get_type() == "EV" and t0 is not None and te is None and d["Id"] == 11:  # DISARMED
                te = d["TimeUS"] / 1e6
        te = te or float(t[-1])

    def at(tt):
        return np.array([np.interp(tt, t, p[:, k]) for k in range(2)])

    def speed(tt):
        return float(np.linalg.norm(at(tt + 0.1) - at(tt - 0.1)) / 0.2)

    return {
        "truth_drift_m": round(float(np.linalg.norm(at(te) - at(t0))), 3),
        "truth_speed_at_fault_m_s": round(speed(t0), 3),
        "truth_speed_at_land_m_s": None if tl is None else round(speed(tl), 3),
        "truth_log": os.path.basename(log_path),
    }


def table(paths: list[str]) -> str:
    """The markdown table of docs/safety.md from result files of this script."""
    rows = [
        "| stack | fault | what ended the flight | safe mode | time to it (s) | drift (m) | touch-down (m/s) | final |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for path in paths:
        with open(path) as fh:
            r = json.load(fh)
        s = r.get("fly_summary") or {}
        how = (s.get("aborted") or s.get("reason") or "killed").split(";")[0]
        hit = r.get("hit_ground_m_s") or r.get("max_descent_below_1m_m_s")
        final = "disarmed" if not r["final"]["armed"] else f"armed in {r['final']['mode']}"
        safe = next((m for t, m, _ in r["modes"] if t == r["time_to_safe_mode_s"]), None)
        drift = f"{r['drift_m']:.2f}"
        if r.get("truth_drift_m") is not None:  # the estimate dead-reckoned: the truth is what counts
            drift = f"**{r['truth_drift_m']:.2f}** in the truth (estimate: {r['drift_m']:.2f})"
        rows.append(
            f"| {r['stack']} | {r['fault']} | {how} | {safe} | {r['time_to_safe_mode_s']} | {drift} | "
            f"{hit if hit is None else f'{hit:.2f}'} | {final} |"
        )
    return "\n".join(rows)


def main(argv=None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    if argv and argv[0] == "--table":
        print(table(argv[1:]))
        return 0
    if argv and argv[0] == "--truth":  # --truth RESULT.json SITL_LOG: the truth's drift into the result
        with open(argv[1]) as fh:
            res = json.load(fh)
        res.update(truth_drift(argv[2]))
        with open(argv[1], "w") as fh:
            json.dump(res, fh, indent=1)
        print(json.dumps({k: v for k, v in res.items() if k.startswith("truth")}))
        return 0
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--stack", choices=("ardupilot", "px4"), required=True)
    p.add_argument("--fault", choices=("sigkill", "sigint", "sigterm", "gps", "wind"), required=True)
    p.add_argument("--watch", type=float, default=40.0, help="seconds to watch after the fault")
    p.add_argument("--out", required=True)
    p.add_argument("fly_args", nargs="+", help="mission and further fly flags (after --)")
    a = p.parse_args(argv)
    w = Watcher(a.stack)
    w.start()
    url = os.environ["SITL_URL"]
    cmd = [
        sys.executable,
        "-m",
        "gcs_regulator.cli",
        "fly",
        *a.fly_args,
        "--connect",
        url,
        "--autopilot",
        a.stack,
        "--set-params",
        "--json",
        "--heartbeat-timeout",
        "60",
    ]
    fly = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    err_lines: list[str] = []
    fired = threading.Event()
    t_fault = [None]

    def read_err() -> None:
        for line in fly.stderr:
            err_lines.append(line)
            if "mission   seg 2" in line and not fired.is_set():
                fired.set()
                t_fault[0] = time.monotonic()
                inject(w, a.stack, a.fault, fly)

    th = threading.Thread(target=read_err, daemon=True)
    th.start()
    deadline = time.monotonic() + 300
    while not fired.is_set() and time.monotonic() < deadline and fly.poll() is None:
        time.sleep(0.1)
    if not fired.is_set():
        print("".join(err_lines[-30:]), file=sys.stderr)
        raise SystemExit("the mission never reached its second segment")
    _, p0 = w.last("pos")
    end = t_fault[0] + a.watch
    while time.monotonic() < end:
        time.sleep(0.2)
    try:
        out, _ = fly.communicate(timeout=30)
    except subprocess.TimeoutExpired:
        fly.kill()
        out, _ = fly.communicate()
    w.stop.set()
    with w.lock:
        ev = list(w.events)
    after = [(t - t_fault[0], k, v) for t, k, v in ev if t >= t_fault[0]]
    safe = next((t for t, k, v in after if k == "mode" and v[0] in SAFE[a.stack]), None)
    modes = []
    for t, k, v in after:
        if k == "mode" and (not modes or modes[-1][1:] != (v[0], v[1])):
            modes.append((round(t, 2), v[0], v[1]))
    pos = [v for t, k, v in after if k == "pos"]
    p_end = pos[-1] if pos else p0
    descent_near_ground = max((v[3] for v in pos if -v[2] < 1.0), default=0.0)
    texts = [(round(t, 2), v) for t, k, v in after if k == "text"]
    hits = [float(v.split(" at ")[1].split()[0]) for _, v in texts if v.startswith("SIM Hit ground at ")]
    res = {
        "stack": a.stack,
        "fault": a.fault,
        "fly_exit_code": fly.returncode,
        "time_to_safe_mode_s": None if safe is None else round(safe, 2),
        "modes": modes,
        "drift_m": round(math.hypot(p_end[0] - p0[0], p_end[1] - p0[1]), 3),
        "position_at_fault_ned_m": [round(v, 3) for v in p0[:3]],
        "position_at_end_ned_m": [round(v, 3) for v in p_end[:3]],
        "max_descent_below_1m_m_s": round(descent_near_ground, 3),
        "hit_ground_m_s": max(hits) if hits else None,
        "final": {"mode": modes[-1][1] if modes else None, "armed": modes[-1][2] if modes else None},
        "statustexts": texts[:40],
        "fly_summary": json.loads(out) if out.strip().startswith("{") else None,
        "fly_stderr_tail": err_lines[-12:],
    }
    with open(a.out, "w") as fh:
        json.dump(res, fh, indent=1)
    print(
        json.dumps(
            {
                k: res[k]
                for k in (
                    "stack",
                    "fault",
                    "time_to_safe_mode_s",
                    "drift_m",
                    "final",
                    "max_descent_below_1m_m_s",
                    "fly_exit_code",
                )
            }
        )
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
