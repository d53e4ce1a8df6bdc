"""MAVSDK-style connection URLs are accepted and translated to pymavlink's; a bad one is refused
with the forms that work."""

from __future__ import annotations

import socket
import subprocess
import sys

import pytest

from conftest import ROOT
from gcs_regulator.errors import InputError
from gcs_regulator.validate import MAVSDK_FORMS, check_url, pymavlink_url


@pytest.mark.parametrize(
    "mavsdk, pymavlink",
    [
        ("udp://:14540", "udpin:0.0.0.0:14540"),  # MAVSDK: a server on every interface
        ("udp://", "udpin:0.0.0.0:14540"),
        ("udp://127.0.0.1:14550", "udpin:127.0.0.1:14550"),
        ("udpin://127.0.0.1:14550", "udpin:127.0.0.1:14550"),
        ("udpout://127.0.0.1:14550", "udpout:127.0.0.1:14550"),
        ("tcp://127.0.0.1:5760", "tcp:127.0.0.1:5760"),
        ("tcpout://127.0.0.1:5760", "tcp:127.0.0.1:5760"),
        ("tcpin://127.0.0.1:5760", "tcpin:127.0.0.1:5760"),
        ("serial:///dev/ttyUSB0:921600", "serial:/dev/ttyUSB0:921600"),
        ("serial:///dev/ttyUSB0", "serial:/dev/ttyUSB0:57600"),
        ("udp://[::1]:14540", "udpin:[::1]:14540"),
        ("udpin:127.0.0.1:14550", "udpin:127.0.0.1:14550"),  # pymavlink's own: unchanged
    ],
)
def test_mavsdk_urls_are_pymavlinks(mavsdk, pymavlink):
    assert pymavlink_url(mavsdk) == pymavlink


@pytest.mark.parametrize("bad", ["http://127.0.0.1:80", "udpout://127.0.0.1", "tcp://:5760"])
def test_a_bad_url_names_the_forms_that_work(bad):
    with pytest.raises(InputError) as e:
        check_url(bad, "--connect")
    assert str(e.value).startswith("--connect: ") and MAVSDK_FORMS in str(e.value)


def _free_udp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.mark.network
@pytest.mark.parametrize("vehicle, ground", [("udpout://127.0.0.1:{p}", "udpin://127.0.0.1:{p}"),
                                             ("udpin://127.0.0.1:{p}", "udpout://127.0.0.1:{p}")])  # fmt: skip
def test_each_mavsdk_udp_form_reaches_the_built_in_vehicle(vehicle, ground):
    """The built-in vehicle started with one MAVSDK URL, a ground link opened with the other:
    the vehicle's heartbeat arrives (both translated by the one helper)."""
    from gcs_regulator.fly import stop_process
    from gcs_regulator.link.gcs import GroundLink

    port = _free_udp_port()
    flag = "--connect" if vehicle.startswith("udpout") else "--listen"
    proc = subprocess.Popen([sys.executable, "-m", "sim", flag, vehicle.format(p=port), "--quiet"], cwd=ROOT,
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)  # fmt: skip
    link = None
    try:
        link = GroundLink(ground.format(p=port))
        link.start_heartbeat()
        hb = link.wait_heartbeat(15.0)
        assert hb is not None and link.target_system >= 1
    finally:
        if link is not None:
            link.close()
        stop_process(proc)
