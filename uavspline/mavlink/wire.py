"""MAVLink 2 framing of the mission-protocol messages without pymavlink's per-message layers.

The mission protocol is stop-and-wait: per item one request comes in and one item goes out.
Through pymavlink's generic path (``mavutil`` ``recv_match`` → ``recv_msg`` → ``parse_char`` →
``decode`` → ``post_message``; ``*_send`` → ``*_encode`` → ``pack``) one such round costs about
60 µs of Python, on loopback more than MAVSDK's whole C++ round trip. This module does the same
work for the few messages the transfer client exchanges, in a few µs:

* :class:`FrameWriter` frames a payload (header with the link's own sequence number and ids,
  CRC with the message's CRC_EXTRA) and writes it to ``mav.file`` as ``MAVLink.send`` would;
  payloads are packed once per item (:meth:`FrameWriter.payload`) and reused for resends.
* :class:`FrameReader` decodes a datagram holding exactly one unsigned MAVLink 2 frame of a
  mission message into the dialect's own message class (``get_type()``, fields,
  ``get_msgbuf()``... all as pymavlink builds them); anything else (other messages, MAVLink 1,
  signed frames, several frames in one datagram, a bad CRC) returns None and goes through
  pymavlink's parser as before.

Both refuse (``for_mav`` returns None) where pymavlink does more than framing: message signing,
a MAVLink 1 dialect, send/receive callbacks. Byte-for-byte agreement with pymavlink is tested
(``tests/test_wire.py``). The field layout (wire order, CRC_EXTRA, extensions) comes from the
dialect's generated classes, never from tables of our own.
"""
from __future__ import annotations

import operator
import struct
import sys

from pymavlink.generator import mavcrc

_BODY = struct.Struct("<BBBBBBHB")  # the MAVLink 2 header after its magic byte
_CRC = struct.Struct("<H")
MAGIC_V2 = 0xFD
_new = object.__new__

#: The messages the transfer client sends and reads in its loops.
MISSION_MESSAGES = ("MISSION_ITEM_INT", "MISSION_REQUEST_INT", "MISSION_REQUEST", "MISSION_ACK",
                    "MISSION_COUNT", "MISSION_ITEM", "MISSION_REQUEST_LIST", "MISSION_CLEAR_ALL")

if mavcrc.mcrf4xx is not None:  # fastcrc, a pymavlink dependency
    _crc16 = mavcrc.mcrf4xx
else:  # pragma: no cover - pymavlink without fastcrc
    def _crc16(buf: bytes, start: int = 0xFFFF) -> int:
        c = mavcrc.x25crc_slow()
        c.crc = start
        c.accumulate(buf)
        return c.crc


class _Spec:
    """One message type of a dialect: class, id, CRC_EXTRA, wire order of the fields."""

    __slots__ = ("cls", "msgid", "crc_extra", "extra", "unpacker", "size", "wire_names", "template")

    def __init__(self, cls):
        self.cls = cls
        self.msgid = int(cls.id)
        self.crc_extra = int(cls.crc_extra)
        self.extra = bytes((self.crc_extra,))
        self.unpacker = cls.unpacker
        self.size = cls.unpacker.size
        # pymavlink: declared field i sits at wire position orders[i]
        names = [None] * len(cls.fieldnames)
        for i, name in enumerate(cls.fieldnames):
            names[cls.orders[i]] = name
        self.wire_names = tuple(names)
        # what the class's __init__ sets besides the fields and the header: copied per message
        proto = cls(*([0] * len(cls.fieldnames)))
        self.template = {k: v for k, v in proto.__dict__.items()
                         if k not in cls.fieldnames and k != "_header"}


def _dialect_of(mav):
    mod = sys.modules.get(type(mav).__module__)
    if mod is None or str(getattr(mod, "WIRE_PROTOCOL_VERSION", "")) != "2.0":
        return None
    return mod


def _specs(mod) -> dict[str, _Spec] | None:
    cache = getattr(mod, "_uavspline_wire_specs", None)
    if cache is not None:
        return cache
    specs = {}
    for name in MISSION_MESSAGES:
        cls = getattr(mod, f"MAVLink_{name.lower()}_message", None)
        if cls is None or any(n != 1 for n in cls.lengths):  # arrays: leave them to pymavlink
            return None
        specs[name] = _Spec(cls)
    mod._uavspline_wire_specs = specs
    return specs


class FrameWriter:
    """Frames and sends mission messages on a pymavlink ``MAVLink`` object (its ``file``)."""

    def __init__(self, mav, specs: dict[str, _Spec]):
        self.mav = mav
        self.specs = specs

    @classmethod
    def for_mav(cls, mav) -> "FrameWriter | None":
        """A writer for ``mav``, or None where pymavlink must send (signing, MAVLink 1, callbacks)."""
        mod = _dialect_of(mav)
        if mod is None or getattr(mav, "file", None) is None:
            return None
        signing = getattr(mav, "signing", None)
        if signing is None or signing.sign_outgoing or getattr(mav, "send_callback", None) is not None:
            return None
        specs = _specs(mod)
        if specs is None:
            return None
        return cls(mav, specs)

    def payload(self, name: str, fields: dict) -> bytes:
        """The message's payload from ``fields`` (every field by name), packed in wire order,
        trailing zeros cut (MAVLink 2)."""
        spec = self.specs[name]
        raw = spec.unpacker.pack(*[fields[n] for n in spec.wire_names])
        return raw.rstrip(b"\0") or raw[:1]

    def payload_maker(self, name: str, fields: dict, var: str):
        """``make(value)``: the payload of ``fields`` with field ``var`` set to ``value``
        (e.g. the seq of a MISSION_REQUEST_INT), without building a dict per message."""
        spec = self.specs[name]
        values = [fields.get(n, 0) for n in spec.wire_names]
        i = spec.wire_names.index(var)
        pack = spec.unpacker.pack

        def make(value) -> bytes:
            values[i] = value
            raw = pack(*values)
            return raw.rstrip(b"\0") or raw[:1]
        return make

    def tuple_packer(self, name: str, names: tuple, fixed: dict):
        """``pack(values)``: the payload from a tuple of the fields ``names`` (in that order)
        plus the ``fixed`` ones; reordered to wire order by one ``itemgetter``."""
        spec = self.specs[name]
        fixed_names = tuple(n for n in spec.wire_names if n not in names)
        missing = [n for n in fixed_names if n not in fixed]
        if missing:
            raise KeyError(f"{name}: no value for {', '.join(missing)}")
        pool = tuple(names) + fixed_names
        extra = tuple(fixed[n] for n in fixed_names)
        getter = operator.itemgetter(*[pool.index(n) for n in spec.wire_names])
        pack = spec.unpacker.pack

        def packer(values: tuple) -> bytes:
            raw = pack(*getter(values + extra))
            return raw.rstrip(b"\0") or raw[:1]
        return packer

    def send_payload(self, name: str, payload: bytes) -> None:
        """Frame ``payload`` with the link's next sequence number and send it (``MAVLink.send``)."""
        spec = self.specs[name]
        mav = self.mav
        msgid = spec.msgid
        body = _BODY.pack(len(payload), 0, 0, mav.seq, mav.srcSystem, mav.srcComponent,
                          msgid & 0xFFFF, msgid >> 16) + payload
        buf = b"\xfd" + body + _CRC.pack(_crc16(spec.extra, _crc16(body, 0xFFFF)))
        mav.file.write(buf)
        mav.seq = (mav.seq + 1) % 256
        mav.total_packets_sent += 1
        mav.total_bytes_sent += len(buf)

    def sender(self, name: str):
        """``send(payload)``: :meth:`send_payload` for message ``name``, with the message's
        constants bound once (the upload sends one item a round through it)."""
        spec = self.specs[name]
        mav = self.mav
        lo, hi = spec.msgid & 0xFFFF, spec.msgid >> 16
        extra = spec.extra
        pack_body, pack_crc = _BODY.pack, _CRC.pack

        def send(payload: bytes) -> None:
            body = pack_body(len(payload), 0, 0, mav.seq, mav.srcSystem, mav.srcComponent, lo, hi) + payload
            buf = b"\xfd" + body + pack_crc(_crc16(extra, _crc16(body, 0xFFFF)))
            mav.file.write(buf)
            mav.seq = (mav.seq + 1) % 256
            mav.total_packets_sent += 1
            mav.total_bytes_sent += len(buf)
        return send

    def send(self, name: str, fields: dict) -> None:
        self.send_payload(name, self.payload(name, fields))


class FrameReader:
    """Decodes single-frame datagrams of the mission messages (None: use pymavlink's parser)."""

    def __init__(self, mav, specs: dict[str, _Spec], header_cls):
        self.mav = mav
        self.specs = specs
        self.by_id = {s.msgid: s for s in specs.values()}
        self.header_cls = header_cls

    @classmethod
    def for_mav(cls, mav) -> "FrameReader | None":
        mod = _dialect_of(mav)
        if mod is None:
            return None
        specs = _specs(mod)
        if specs is None:
            return None
        return cls(mav, specs, mod.MAVLink_header)

    def unpacker(self, name: str, framed: bool = False):
        """``(unpack(data), wire_names)``: ``unpack`` gives the field values (in the order of
        ``wire_names``) of a datagram that :meth:`decode` would decode as message ``name``,
        without building the message object, and None for anything else (another message,
        a bad CRC, MAVLink 1, signing, several frames...), which then goes to :meth:`decode`.
        For the upload's one message a round (MISSION_REQUEST_INT): ~2 µs instead of ~8.

        ``framed``: the caller has already checked that ``data`` is exactly one unsigned
        MAVLink 2 frame of this message (:meth:`uavspline.mavlink.link.Link.frame_receiver` does);
        only the CRC, signing and hooks are checked then.
        """
        spec = self.specs[name]
        msgid, size, extra, unpack = spec.msgid, spec.size, spec.extra, spec.unpacker.unpack
        lo, mid, hi = msgid & 0xFF, (msgid >> 8) & 0xFF, msgid >> 16
        pads = [bytes(size - k) for k in range(size + 1)]  # MAVLink 2 trailing-zero truncation
        mav = self.mav

        def unpack_frame(data: bytes):
            n = len(data)
            if not framed and (n < 12 or data[0] != MAGIC_V2 or data[2] != 0 or n != data[1] + 12
                               or data[7] != lo or data[8] != mid or data[9] != hi):
                return None
            if mav.signing.secret_key is not None or mav.callback is not None:
                return None  # pymavlink checks signatures / calls its hooks
            if _crc16(extra, _crc16(data[1:n - 2], 0xFFFF)) != data[n - 2] | (data[n - 1] << 8):
                return None
            mlen = data[1]
            if mlen <= size:
                values = unpack(data[10:n - 2] + pads[mlen])
            else:
                values = unpack(data[10:10 + size])  # extensions this dialect does not know
            mav.total_packets_received += 1
            mav.total_bytes_received += n
            return values
        return unpack_frame, spec.wire_names

    def decode(self, data: bytes):
        """The message in ``data``, or None when pymavlink's parser must handle it."""
        n = len(data)
        if n < 12 or data[0] != MAGIC_V2 or data[2] != 0 or n != data[1] + 12:
            return None  # MAVLink 1, signed / unknown incompat flags, several or partial frames
        spec = self.by_id.get(data[7] | (data[8] << 8) | (data[9] << 16))
        if spec is None:
            return None
        mav = self.mav
        if mav.signing.secret_key is not None or mav.callback is not None:
            return None  # pymavlink checks signatures / calls its hooks
        crc = data[n - 2] | (data[n - 1] << 8)
        if _crc16(spec.extra, _crc16(data[1:n - 2], 0xFFFF)) != crc:
            return None  # pymavlink reports / drops it as it always did
        mlen = data[1]
        body = data[10:n - 2]
        if mlen == spec.size:
            payload = body
        elif mlen < spec.size:
            payload = body + bytes(spec.size - mlen)  # MAVLink 2 trailing-zero truncation
        else:
            payload = body[:spec.size]  # extensions this dialect does not know
        msg = _new(spec.cls)
        d = msg.__dict__
        d.update(spec.template)
        d.update(zip(spec.wire_names, spec.unpacker.unpack(payload)))
        d["_header"] = self.header_cls(spec.msgid, 0, data[3], mlen, data[4], data[5], data[6])
        d["_msgbuf"] = bytearray(data)
        d["_payload"] = body
        d["_crc"] = crc
        mav.total_packets_received += 1
        mav.total_bytes_received += n
        return msg
