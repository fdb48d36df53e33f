"""A tiny scripted vehicle built from pymavlink messages, for the cases no real implementation
produces on demand: a given error ACK at a given seq, MISSION_REQUEST instead of _INT, an early
ACCEPTED, a request beyond the count, a late final ACK, a vehicle that goes silent.

It listens on ``udpin:127.0.0.1:PORT`` as system 1 / component 1, sends ArduPilot heartbeats,
stores uploaded items (location altitudes in whole centimetres, as ArduPilot), and serves them
on download. ``script`` keys (all optional):

request         "MISSION_REQUEST" (default, like ArduPilot) or "MISSION_REQUEST_INT"
count_ack       MAV_MISSION_RESULT sent in reply to MISSION_COUNT (NO_SPACE, DENIED)
error_at        (seq, code): on receiving item seq, send ACK code and stop
ack_13_at       seq: on receiving item seq, send ACK INVALID_SEQUENCE, then go on (ArduPilot)
denied_at       seq: a stale DENIED after item seq, then go on
accept_early_at seq: send ACCEPTED right after item seq
request_beyond  True: after item 0, request seq == count
order           list of seqs to request in that order (each must be answered before the next)
repeat_seq      seq: request it forever
silent_after    seq: stop answering after item seq
final_ack_delay seconds before the final ACK
no_final_ack    True: never send the final ACK
download_ack    code: answer MISSION_REQUEST_LIST with this ACK instead of a count
stray           True: also send requests from system 7, and a fence request, before each real one
download_strict True: serve a download as PX4's handle_mission_request_both does: only the next
                seq or the one before it; any other seq ends the download with MAV_MISSION_ERROR
"""
from __future__ import annotations

import os
import threading
import time

import numpy as np

os.environ.setdefault("MAVLINK20", "1")
from pymavlink import mavutil  # noqa: E402

from uavspline.mavlink.sim import free_udp_port  # noqa: E402


#: ``AP_Mission::stored_in_location``: these keep their altitude as integer centimetres.
_LOCATION_COMMANDS = {16, 17, 18, 19, 21, 22, 30, 31, 82, 84, 85, 92, 94, 179, 189, 191, 201}


def _held_as_ardupilot(d: dict) -> dict:
    """An uploaded item as ArduPilot keeps it: a location altitude becomes
    ``(int32)(float32(z) * 100.0f)`` centimetres, served back as float32 ``cm / 100``."""
    if d.get("command") not in _LOCATION_COMMANDS or d.get("z") != d.get("z"):
        return d
    cm = int(np.float32(d["z"]) * np.float32(100.0))  # float32 product, cut toward zero
    return {**d, "z": float(np.float32(cm) / np.float32(100.0))}


class ScriptedVehicle:
    def __init__(self, script: dict | None = None, items: list | None = None):
        self.script = dict(script or {})
        self.port = free_udp_port()
        self.conn = mavutil.mavlink_connection(f"udpin:127.0.0.1:{self.port}", source_system=1,
                                               source_component=1)
        self.stray = mavutil.mavlink.MAVLink(self.conn, srcSystem=7, srcComponent=1)
        self.items = list(items or [])  # stored MISSION_ITEM_INT messages (as dicts)
        self.counts_received = 0
        self.items_received = []  # seqs in arrival order
        self.acks_received = []
        self.download_requests = []  # seqs of MISSION_REQUEST_INT received, in order
        self.request_lists = 0
        self._expected = None  # download_strict: the next seq it serves (None: no download)
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)

    @property
    def client_url(self) -> str:
        return f"udpout:127.0.0.1:{self.port}"

    def __enter__(self):
        self._thread.start()
        return self

    def __exit__(self, *exc):
        self._stop.set()
        self._thread.join(timeout=3)
        self.conn.close()

    # -- helpers
    def _request(self, seq: int) -> None:
        m = self.conn.mav
        if self.script.get("stray"):
            self.conn.write(self.stray.mission_request_int_encode(255, 190, seq).pack(self.stray))
            m.mission_request_int_send(255, 190, seq, 1)  # a fence request: not ours to answer
        if self.script.get("request", "MISSION_REQUEST") == "MISSION_REQUEST":
            m.mission_request_send(255, 190, seq, 0)
        else:
            m.mission_request_int_send(255, 190, seq, 0)

    def _ack(self, code: int) -> None:
        self.conn.mav.mission_ack_send(255, 190, code, 0)

    def _run(self) -> None:
        s = self.script
        last_hb = 0.0
        upload = None  # dict(count, pending list, received dict)
        while not self._stop.is_set():
            if time.monotonic() - last_hb > 0.5:
                self.conn.mav.heartbeat_send(1, 3, 0, 0, 0)  # fixed wing, ArduPilot
                last_hb = time.monotonic()
            msg = self.conn.recv_match(blocking=True, timeout=0.05)
            if msg is None:
                continue
            t = msg.get_type()
            if t == "MISSION_COUNT":
                self.counts_received += 1
                if "count_ack" in s:
                    self._ack(s["count_ack"])
                    continue
                n = msg.count
                order = list(s.get("order", range(n)))
                upload = {"count": n, "order": order, "got": {}}
                if n == 0:
                    self.items = []
                    self._ack(0)
                    upload = None
                    continue
                self._request(order[0])
            elif t == "MISSION_CLEAR_ALL":
                self.items = []
                self._ack(0)
            elif t == "MISSION_ITEM_INT" and upload is not None:
                seq = msg.seq
                self.items_received.append(seq)
                upload["got"][seq] = msg.to_dict()
                if s.get("silent_after") == seq:
                    upload = None
                    continue
                if "error_at" in s and s["error_at"][0] == seq:
                    self._ack(s["error_at"][1])
                    upload = None
                    continue
                if s.get("ack_13_at") == seq and not upload.get("did13"):
                    upload["did13"] = True
                    self._ack(13)
                if s.get("denied_at") == seq and not upload.get("didD"):
                    upload["didD"] = True
                    self._ack(14)
                if s.get("accept_early_at") == seq:
                    self._ack(0)
                    upload = None
                    continue
                if s.get("request_beyond"):
                    self._request(upload["count"])
                    continue
                if "repeat_seq" in s:
                    self._request(s["repeat_seq"])
                    continue
                order = upload["order"]
                if seq in order:
                    order.remove(seq)
                if order:
                    self._request(order[0])
                else:
                    got = upload["got"]
                    self.items = [_held_as_ardupilot(got[i]) for i in range(upload["count"])]
                    upload = None
                    if s.get("no_final_ack"):
                        continue
                    time.sleep(s.get("final_ack_delay", 0.0))
                    self._ack(0)
            elif t == "MISSION_REQUEST_LIST":
                if "download_ack" in s:
                    self._ack(s["download_ack"])
                    continue
                self.request_lists += 1
                self._expected = 0
                self.conn.mav.mission_count_send(255, 190, len(self.items), 0)
            elif t == "MISSION_REQUEST_INT" and msg.seq < len(self.items):
                self.download_requests.append(msg.seq)
                if s.get("download_strict"):
                    if self._expected is None:
                        continue  # no download going on: ignored, as PX4 in its idle state
                    if msg.seq == self._expected:
                        self._expected += 1
                    elif msg.seq != self._expected - 1:
                        self._expected = None
                        self._ack(1)  # MAV_MISSION_ERROR: "Unexpected waypoint index, aborting"
                        continue
                d = dict(self.items[msg.seq])
                for k in ("mavpackettype", "target_system", "target_component"):
                    d.pop(k, None)
                self.conn.mav.mission_item_int_send(255, 190, **d)
            elif t == "MISSION_ACK":
                self.acks_received.append(msg.type)
