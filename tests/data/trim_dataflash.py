"""Trim an ArduPilot dataflash log to the records ``gcs-regulator identify`` reads, for a test
fixture: every FMT / FMTU / UNIT / MULT / PARM record, and in a window of boot time GUIA, ATT,
XKF1 of EKF core 0, and ANG and RATE decimated (tests/data/README.md).

    python tests/data/trim_dataflash.py IN.BIN OUT.BIN T0_S T1_S
"""

from __future__ import annotations

import struct
import sys

#: record name -> keep every n-th
KEEP = {"GUIA": 1, "ATT": 1, "XKF1": 1, "ANG": 4, "RATE": 4}
ALWAYS = ("FMTU", "UNIT", "MULT", "PARM")
FMT_ID, FMT_LENGTH = 128, 89


def trim(data: bytes, t0_s: float, t1_s: float) -> bytes:
    formats = {FMT_ID: (FMT_LENGTH, "FMT", "BBnNZ")}
    out, seen, i = bytearray(), {}, 0
    while i + 3 <= len(data):
        if data[i] != 0xA3 or data[i + 1] != 0x95 or data[i + 2] not in formats:
            i += 1
            continue
        length, name, fmt = formats[data[i + 2]]
        msg = data[i : i + length]
        if len(msg) < length:
            break
        i += length
        if name == "FMT":
            formats[msg[3]] = (msg[4], msg[5:9].rstrip(b"\0").decode(), msg[9:25].rstrip(b"\0").decode())
            out += msg
        elif name in ALWAYS:
            out += msg
        elif name in KEEP and fmt[0] == "Q" and t0_s <= struct.unpack_from("<Q", msg, 3)[0] / 1e6 <= t1_s:
            if name == "XKF1" and msg[11] != 0:  # C, the EKF core, follows TimeUS
                continue
            seen[name] = seen.get(name, 0) + 1
            if (seen[name] - 1) % KEEP[name] == 0:
                out += msg
    return bytes(out)


if __name__ == "__main__":
    src, dst, t0, t1 = sys.argv[1], sys.argv[2], float(sys.argv[3]), float(sys.argv[4])
    with open(src, "rb") as fh:
        trimmed = trim(fh.read(), t0, t1)
    with open(dst, "wb") as fh:
        fh.write(trimmed)
