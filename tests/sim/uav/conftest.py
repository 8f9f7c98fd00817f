"""A raw pymavlink ground station on a UDP socket, and a fixture starting a simulator that talks to it."""

from __future__ import annotations

import socket
import struct
import time
from collections.abc import Callable, Iterator
from typing import Any

import pytest
from pymavlink.dialects.v20 import common as mav2

from sim.uav import MavlinkVehicleServer, SimConfig


class Peer:
    """A ground station on a plain UDP socket listening where the sim sends (``udpin``)."""

    def __init__(self, target_system: int = 1) -> None:
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.sock.settimeout(0.05)
        self.port = int(self.sock.getsockname()[1])
        self.addr: tuple[str, int] | None = None
        self.mav = mav2.MAVLink(self, srcSystem=250, srcComponent=190)
        self.raw: list[bytes] = []
        self.target_system = target_system
        self.on_message: Callable[[Any], None] | None = None  # sees every message collected

    def write(self, buf: bytes) -> None:
        assert self.addr is not None
        self.sock.sendto(buf, self.addr)

    def collect(self, seconds: float, types: set[str] | None = None) -> list[Any]:
        out: list[Any] = []
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            try:
                data, self.addr = self.sock.recvfrom(65535)
            except TimeoutError:
                continue
            self.raw.append(data)
            for m in self.mav.parse_buffer(data) or []:
                if self.on_message is not None:
                    self.on_message(m)
                if types is None or m.get_type() in types:
                    out.append(m)
        return out

    def first(self, mtype: str, timeout_s: float = 2.0, cond: Callable[[Any], bool] | None = None) -> Any:
        end = time.monotonic() + timeout_s
        while time.monotonic() < end:
            for m in self.collect(0.05, {mtype}):
                if cond is None or cond(m):
                    return m
        raise AssertionError(f"no {mtype} within {timeout_s} s")

    def command(self, command: int, *params: float, timeout_s: float = 2.0) -> tuple[Any, list[Any]]:
        """COMMAND_LONG to the vehicle; (its COMMAND_ACK, the STATUSTEXTs that came with it)."""
        p = list(params) + [0.0] * (7 - len(params))
        self.mav.command_long_send(self.target_system, 1, command, 0, *p)
        texts: list[Any] = []
        end = time.monotonic() + timeout_s
        while time.monotonic() < end:
            batch = self.collect(0.05, {"COMMAND_ACK", "STATUSTEXT"})
            texts += [m for m in batch if m.get_type() == "STATUSTEXT"]
            acks = [m for m in batch if m.get_type() == "COMMAND_ACK" and m.command == command]
            if acks:
                texts += self.collect(0.15, {"STATUSTEXT"})
                return acks[0], texts
        raise AssertionError(f"no COMMAND_ACK for {command} within {timeout_s} s")

    def set_int_param(self, name: str, value: int) -> Any:
        """PARAM_SET of a PX4 integer parameter (bytewise encoding); returns the PARAM_VALUE echo."""
        encoded = struct.unpack("<f", struct.pack("<i", value))[0]
        self.mav.param_set_send(self.target_system, 1, name.encode("ascii"), encoded,
                                mav2.MAV_PARAM_TYPE_INT32)
        return self.first("PARAM_VALUE", cond=lambda m: m.param_id == name)

    def upload_mission(self, items: list[tuple[int, float, float, float]], timeout_s: float = 20.0) -> int:
        """Upload (command, lat deg, lon deg, alt rel m) items over the mission protocol; MISSION_ACK type."""
        self.mav.mission_count_send(self.target_system, 1, len(items), 0)
        end = time.monotonic() + timeout_s
        while time.monotonic() < end:
            for m in self.collect(0.05, {"MISSION_REQUEST_INT", "MISSION_ACK"}):
                if m.get_type() == "MISSION_ACK":
                    return int(m.type)
                cmd, lat, lon, alt = items[m.seq]
                self.mav.mission_item_int_send(
                    self.target_system, 1, m.seq, mav2.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, cmd, 0, 1,
                    0.0, 0.0, 0.0, float("nan"), round(lat * 1e7), round(lon * 1e7), alt, 0)
        raise AssertionError("mission upload timed out")

    def close(self) -> None:
        self.sock.close()


@pytest.fixture
def sim_link() -> Iterator[Callable[..., tuple[MavlinkVehicleServer, Peer]]]:
    """Factory: ``sim_link(**SimConfig fields)`` starts a simulator sending to a fresh :class:`Peer`."""
    started: list[tuple[MavlinkVehicleServer, Peer]] = []

    def make(**config: Any) -> tuple[MavlinkVehicleServer, Peer]:
        config.setdefault("system_id", 5)
        peer = Peer(target_system=config["system_id"])
        server = MavlinkVehicleServer(SimConfig(target_port=peer.port, **config))
        server.start()
        started.append((server, peer))
        peer.first("HEARTBEAT")
        return server, peer

    yield make
    for server, peer in started:
        server.stop()
        peer.close()
