"""Helpers for tests that talk to the built-in vehicle over loopback (ephemeral ports)."""

from __future__ import annotations

import contextlib
import subprocess
import sys
import threading
import time

from gcs_regulator.fly import stop_process
from gcs_regulator.link.gcs import GroundLink
from gcs_regulator.link.mavlink import local_port, mavlink
from sim.vehicle import SimConfig, SimVehicle


@contextlib.contextmanager
def vehicle_for_fly(**cfg):
    """A built-in vehicle in a thread sending to a free loopback port that nothing holds yet:
    (the udpin URL for ``fly --connect``, the vehicle)."""
    import socket

    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.bind(("127.0.0.1", 0))
    port = sock.getsockname()[1]
    sock.close()
    v = SimVehicle(SimConfig(url=f"udpout:127.0.0.1:{port}", **cfg))
    th = threading.Thread(target=v.run, daemon=True)
    th.start()
    try:
        yield f"udpin:127.0.0.1:{port}", v
    finally:
        v.stop()
        th.join(5.0)


@contextlib.contextmanager
def vehicle_in_thread(signing_key_gcs=None, **cfg):
    """A GroundLink on udpin:127.0.0.1:<ephemeral> and a SimVehicle thread sending to it."""
    link = GroundLink("udpin:127.0.0.1:0", signing_key=signing_key_gcs)
    port = local_port(link.conn)
    veh = SimVehicle(SimConfig(url=f"udpout:127.0.0.1:{port}", **cfg))
    th = threading.Thread(target=veh.run, daemon=True)
    th.start()
    try:
        link.wait_heartbeat(10.0)
        yield link, veh
    finally:
        veh.stop()
        th.join(5.0)
        link.close()
        assert not th.is_alive()


@contextlib.contextmanager
def vehicle_process(*args):
    """``python -m sim`` as a subprocess sending to our ephemeral udpin port; stopped by pid."""
    link = GroundLink("udpin:127.0.0.1:0")
    port = local_port(link.conn)
    proc = subprocess.Popen(
        [sys.executable, "-m", "sim", "--connect", f"udpout:127.0.0.1:{port}", "--quiet", *args],
        stdin=subprocess.DEVNULL,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
    )
    try:
        yield link, proc
    finally:
        stop_process(proc)
        link.close()


def stream_attitude(
    link, seconds_wall: float, q, thrust: float, rate_hz: float = 50.0, mask: int = 0b111
) -> None:
    end = time.monotonic() + seconds_wall
    while time.monotonic() < end:
        link.send(
            link.conn.mav.set_attitude_target_encode(
                0, link.target_system, link.target_component, mask, list(q), 0, 0, 0, thrust
            )
        )
        link.poll(1.0 / rate_hz)


def arm_offboard(link, q=(1, 0, 0, 0), thrust=0.0):
    link.command_ok(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1, what="arm")
    stream_attitude(link, 0.05, q, thrust)
    link.command_ok(mavlink.MAV_CMD_DO_SET_MODE, 1, 1, 0, what="offboard")


def spawn_mavproxy(port: int, state_dir):
    """MAVProxy (pexpect) listening for a vehicle on udpin:127.0.0.1:PORT, its state in ``state_dir``."""
    import pexpect

    return pexpect.spawn(
        sys.executable,
        [
            "-m",
            "MAVProxy.mavproxy",
            f"--master=udpin:127.0.0.1:{port}",
            "--nowait",
            f"--state-basedir={state_dir}",
        ],
        encoding="utf-8",
        timeout=30,
    )


class Router(threading.Thread):
    """A MAVLink router on loopback, as MAVProxy ``--out udp:…`` is: the vehicle sends to its
    first port (the udpin URL ``vehicle_url`` it is given), every datagram from the vehicle goes
    to each output port, and what each output's client sends goes to the vehicle."""

    def __init__(self, outputs: int = 2) -> None:
        import socket

        super().__init__(daemon=True)
        self.vehicle_sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.vehicle_sock.bind(("127.0.0.1", 0))
        self.vehicle_url = f"udpout:127.0.0.1:{self.vehicle_sock.getsockname()[1]}"
        self.outs = []
        for _ in range(outputs):
            probe = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
            probe.bind(("127.0.0.1", 0))
            port = probe.getsockname()[1]
            probe.close()
            s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
            s.bind(("127.0.0.1", 0))
            self.outs.append((s, ("127.0.0.1", port)))
        #: the udpin URLs the clients listen on
        self.client_urls = [f"udpin:127.0.0.1:{addr[1]}" for _, addr in self.outs]
        self.stop = threading.Event()

    def run(self) -> None:
        import select

        vehicle = None
        socks = [self.vehicle_sock] + [s for s, _ in self.outs]
        while not self.stop.is_set():
            ready, _, _ = select.select(socks, [], [], 0.1)
            for s in ready:
                try:
                    data, addr = s.recvfrom(65536)
                except OSError:
                    continue
                if s is self.vehicle_sock:
                    vehicle = addr
                    for out, dest in self.outs:
                        out.sendto(data, dest)
                elif vehicle is not None:
                    self.vehicle_sock.sendto(data, vehicle)

    def close(self) -> None:
        self.stop.set()
        self.join(2.0)
        for s in [self.vehicle_sock] + [s for s, _ in self.outs]:
            s.close()
