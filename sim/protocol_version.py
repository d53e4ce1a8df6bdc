"""PROTOCOL_VERSION (message 300), which pymavlink's generated dialects do not define.

Built on pymavlink's own message base class, so packing, CRC and signing are pymavlink's.
Fields (common.xml): version, min_version, max_version (uint16), spec_version_hash and
library_version_hash (uint8[8]); CRC extra 217.
"""

from __future__ import annotations

import struct

from gcs_regulator.link.mavlink import mavlink


class MAVLink_protocol_version_message(mavlink.MAVLink_message):
    id = 300
    msgname = "PROTOCOL_VERSION"
    fieldnames = ["version", "min_version", "max_version", "spec_version_hash", "library_version_hash"]
    ordered_fieldnames = fieldnames
    fieldtypes = ["uint16_t", "uint16_t", "uint16_t", "uint8_t", "uint8_t"]
    fielddisplays_by_name: dict = {}
    fieldenums_by_name: dict = {}
    fieldunits_by_name: dict = {}
    native_format = bytearray(b"<HHHBB")
    format = "<HHH8s8s"
    orders = [0, 1, 2, 3, 4]
    lengths = [1, 1, 1, 8, 8]
    array_lengths = [0, 0, 0, 8, 8]
    crc_extra = 217
    unpacker = struct.Struct("<HHH8s8s")
    instance_field = None
    instance_offset = -1

    def __init__(
        self,
        version: int,
        min_version: int,
        max_version: int,
        spec_version_hash: bytes,
        library_version_hash: bytes,
    ):
        mavlink.MAVLink_message.__init__(self, self.id, self.msgname)
        self._fieldnames = self.fieldnames
        self._instance_field = self.instance_field
        self._instance_offset = self.instance_offset
        self.version = version
        self.min_version = min_version
        self.max_version = max_version
        self.spec_version_hash = spec_version_hash
        self.library_version_hash = library_version_hash

    def pack(self, mav, force_mavlink1: bool = False) -> bytes:
        payload = self.unpacker.pack(
            self.version,
            self.min_version,
            self.max_version,
            self.spec_version_hash,
            self.library_version_hash,
        )
        return self._pack(mav, self.crc_extra, payload, force_mavlink1=force_mavlink1)


def protocol_version_message() -> MAVLink_protocol_version_message:
    """MAVLink 2 (version 200, min 100, max 200), hashes zero."""
    return MAVLink_protocol_version_message(200, 100, 200, bytes(8), bytes(8))
