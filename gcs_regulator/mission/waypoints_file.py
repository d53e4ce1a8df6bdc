"""``QGC WPL 110`` text files (``.waypoints``): the mission files of MAVProxy (``wp save`` /
``wp load``, pymavlink's MAVWPLoader) and Mission Planner — a file shell.

Line 1 is the header, line 2 home (item 0: its latitude, longitude, altitude AMSL), each later
line a mission item ``seq current frame command p1 p2 p3 p4 lat lon alt autocontinue``, tab or
space separated.  Read into the document shape of a QGroundControl ``.plan``
(:mod:`~gcs_regulator.mission.qgc_plan` takes it from there, validation and geodesy included) and
written from one.
"""

from __future__ import annotations

from ..errors import InputError

WPL_HEADER = "QGC WPL 110"


def has_header(path: str) -> bool:
    """Whether the file at ``path`` starts with the ``QGC WPL 110`` header."""
    try:
        with open(path, "rb") as fh:
            return fh.read(len(WPL_HEADER)).decode("ascii", "replace") == WPL_HEADER
    except OSError:
        return False


def read_waypoints(path: str, text: str) -> dict:
    """A ``QGC WPL 110`` file as a plan document: line 0 is home (its lat, lon, alt AMSL), each
    later line an item ``seq current frame command p1 p2 p3 p4 lat lon alt autocontinue`` (tab or
    space separated), so that every later step is the ``.plan`` path's, validation included."""
    lines = [
        ln for ln in text.splitlines() if ln.strip() and not ln.lstrip().startswith("#")
    ]  # (comments: mavwp)
    if not lines or lines[0].strip() != WPL_HEADER:
        raise InputError(f"{path}: not a waypoint file (its first line must be {WPL_HEADER!r})")
    rows = []
    for n, ln in enumerate(lines[1:], start=2):
        f = ln.split()
        if len(f) != 12:
            raise InputError(
                f"{path}: line {n}: expected 12 fields (seq current frame command p1..p4 lat lon alt autocontinue), got {len(f)}"
            )
        try:
            ints = [int(f[k]) for k in (0, 1, 2, 3, 11)]
            vals = [float(v) for v in f[4:11]]
        except ValueError:
            raise InputError(f"{path}: line {n}: not numbers: {ln.strip()!r}") from None
        rows.append((ints, vals))
    if not rows:
        raise InputError(f"{path}: no home line (line 2)")
    (_, _, _, _, _), hv = rows[0]
    home = [hv[4], hv[5], hv[6]]
    items = []
    for (seq, _cur, frame, cmd, auto), v in rows[1:]:
        items.append(
            {"type": "SimpleItem", "command": cmd, "frame": frame, "autoContinue": bool(auto), "doJumpId": seq,
             "params": [v[0], v[1], v[2], v[3], v[4], v[5], v[6]]}
        )  # fmt: skip
    if not items:
        raise InputError(f"{path}: no mission items after home")
    return {
        "fileType": "Plan",
        "groundStation": "QGC WPL 110",
        "version": 1,
        "mission": {
            "version": 2,
            "firmwareType": 0,
            "vehicleType": 2,
            "plannedHomePosition": home,
            "items": items,
        },
        "geoFence": {"circles": [], "polygons": [], "version": 2},
        "rallyPoints": {"points": [], "version": 2},
    }


def format_waypoints(home, items: list) -> str:
    """Home and a plan's items as a ``QGC WPL 110`` file (as MAVProxy's `wp save` writes one)."""
    out = [
        WPL_HEADER,
        "\t".join(
            [
                "0",
                "1",
                "0",
                "16",
                "0",
                "0",
                "0",
                "0",
                f"{home[0]:.8f}",
                f"{home[1]:.8f}",
                f"{home[2]:.6f}",
                "1",
            ]
        ),
    ]
    seq = 1
    for it in items:
        if not (isinstance(it, dict) and it.get("type") == "SimpleItem"):
            raise InputError(
                "a waypoint file holds simple items only: this plan has a complex item (write a .plan)"
            )
        p = [0.0 if v is None else float(v) for v in it["params"]]
        out.append(
            "\t".join(
                [str(seq), "0", str(int(it.get("frame", 3))), str(int(it["command"]))]
                + [f"{x:.8f}" for x in p[:4]]
                + [f"{p[4]:.8f}", f"{p[5]:.8f}", f"{p[6]:.6f}", "1" if it.get("autoContinue", True) else "0"]
            )
        )
        seq += 1
    return "\n".join(out) + "\n"
