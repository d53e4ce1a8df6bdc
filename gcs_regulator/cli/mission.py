"""``gcs-regulator mission upload|download|convert``: move a mission between a file and a vehicle
(MAVLink mission protocol), or from one file format to another (``.toml``, ``.plan``, ``.waypoints``).

Exit codes: 0 done, 2 bad input, 3 the link failed (no heartbeat, the exchange timed out or
was refused; the vehicle keeps the mission it had).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from ..link.gcs import GroundLink

import json
import math
import os
import sys

from ..errors import InputError, LinkError, LinkTimeout
from ..validate import check_output_file, check_url


def add_parser(sub) -> None:
    p = sub.add_parser(
        "mission",
        help="upload a QGroundControl .plan to a vehicle, download the vehicle's mission as a .plan, "
        "or convert a mission among .toml, .plan and .waypoints",
    )
    p.add_argument("action", choices=("upload", "download", "convert"))
    p.add_argument(
        "file", nargs="?", help="upload: the .plan to store on the vehicle; convert: the mission to read"
    )
    p.add_argument(
        "target", nargs="?", help="convert: the file to write (.toml, .plan, or .waypoints / .txt)"
    )
    p.add_argument(
        "--connect", metavar="URL", help="upload, download: pymavlink connection string of the vehicle"
    )
    p.add_argument(
        "--home",
        metavar="LAT,LON,ALT",
        help="convert a .toml to a .plan / .waypoints: where on the earth the mission's home is (deg, deg, m AMSL)",
    )
    p.add_argument(
        "--speed",
        type=float,
        metavar="M/S",
        help="convert a .plan: time its segments at this speed (default: the plan's hoverSpeed, else cruiseSpeed, else 5 m/s)",
    )
    p.add_argument(
        "-o", "--output", metavar="FILE.plan", help="download: where to write the vehicle's mission"
    )
    p.add_argument(
        "--timeout",
        type=float,
        default=30.0,
        metavar="S",
        help="give the whole exchange this long (wall s, default 30)",
    )
    p.add_argument("--signing-key", metavar="FILE", help="MAVLink 2 signing key (32 bytes or 64 hex digits)")
    p.add_argument("--json", action="store_true", help="one JSON object on stdout")
    p.set_defaults(func=run)


def connect_vehicle(url: str, signing_key_path: str | None, timeout_s: float = 15.0) -> GroundLink:
    from ..link.gcs import GroundLink
    from ..link.mavlink import load_signing_key

    link = GroundLink(url, signing_key=load_signing_key(signing_key_path) if signing_key_path else None)
    link.start_heartbeat()
    try:
        link.wait_heartbeat(timeout_s)
    except BaseException:
        link.close()
        raise
    return link


def _convert(args) -> int:
    from ..mission.convert import convert, parse_home
    from ..report import json_text

    if not (args.file and args.target):
        raise InputError(
            "mission convert: name the mission to read and the file to write: mission convert IN OUT"
        )
    if args.speed is not None and not (args.speed > 0 and math.isfinite(args.speed)):
        raise InputError(f"--speed: must be > 0 m/s, got {args.speed:g}")
    check_output_file(args.target, "mission convert")
    out = convert(args.file, args.target, parse_home(args.home), args.speed)
    if args.json:
        print(json_text(out))
    else:
        print(
            f"mission convert: {out['input']} -> {out['output']}: {out['waypoints']} waypoints, {out['segments']} segments, {out['duration_s']:g} s"
        )
        for what in out["not_carried"]:
            print(f"  not in {os.path.basename(out['output'])}: {what}", file=sys.stderr)
    return 0


def run(args) -> int:
    from ..link import missions
    from ..mission.qgc_plan import load_plan, plan_from_items, read_plan, simple_items, waypoints_text
    from ..report import json_text

    if args.action == "convert":
        return _convert(args)
    if not args.connect:
        raise InputError(
            f"mission {args.action}: --connect URL: the vehicle to {args.action} {'to' if args.action == 'upload' else 'from'}"
        )
    check_url(args.connect, "--connect")
    if not (args.timeout > 0):
        raise InputError(f"--timeout: must be > 0 s, got {args.timeout:g}")
    if args.action == "upload":
        if not args.file:
            raise InputError("mission upload: name the .plan file to upload")
        from ..mission.qgc_plan import is_plan_path

        if not is_plan_path(args.file):
            raise InputError(
                f"{args.file}: mission upload takes a QGroundControl .plan or a QGC WPL 110 .waypoints file"
            )
        load_plan(args.file)  # what `check` validates, with its messages: nothing is uploaded that it refuses
        doc = read_plan(args.file)
        items = simple_items(doc, args.file)
        home = doc["mission"].get("plannedHomePosition") or [0.0, 0.0, 0.0]
    else:
        if not args.output:
            raise InputError("mission download: say where to write it: -o FILE.plan")
        check_output_file(args.output, "--output")
    say = (lambda s: None) if args.json else (lambda s: print(s, file=sys.stderr, flush=True))
    try:
        link = connect_vehicle(args.connect, args.signing_key)
    except (LinkError, LinkTimeout) as exc:
        print(f"gcs-regulator mission: error: {exc}", file=sys.stderr)
        return 3
    try:
        if args.action == "upload":
            stored = missions.with_home_item(link, items, home)
            missions.upload(link, stored, timeout_s=args.timeout, say=say)
            out = {"action": "upload", "file": args.file, "items": len(items), "stored_items": len(stored)}
        else:
            got = missions.download(link, timeout_s=args.timeout, say=say)
            home_lla, _ = missions.home(link, timeout_s=args.timeout)
            flown = got[1:] if missions.home_item_first(link) and got else got
            doc = plan_from_items(flown, home_lla)
            with open(args.output, "w") as fh:
                if args.output.lower().endswith((".waypoints", ".txt")):
                    fh.write(waypoints_text(doc))  # MAVProxy's and Mission Planner's format
                else:
                    json.dump(doc, fh, indent=4)
                    fh.write("\n")
            out = {
                "action": "download",
                "output": args.output,
                "items": len(flown),
                "stored_items": len(got),
                "home_lat_lon_alt": list(home_lla),
            }
    except (LinkError, LinkTimeout) as exc:
        print(f"gcs-regulator mission: error: {exc}", file=sys.stderr)
        return 3
    finally:
        link.close()
    print(
        json_text(out)
        if args.json
        else f"mission {args.action}: {out['items']} items "
        + ("from " + args.file if args.action == "upload" else "to " + args.output)
    )
    return 0
