"""Device emulators that speak the real protocols, for tests and bring-up without the car.

- :class:`VescEmulator`: a pseudo-terminal that behaves as a VESC of a given firmware version on a serial
  port (decodes every packet the driver sends, answers COMM_FW_VERSION and COMM_GET_VALUES in that
  firmware's layout); it can vanish and come back like an unplugged USB cable.
- :class:`MotiveEmulator`: OptiTrack Motive's NatNet server: answers NAT_CONNECT and NAT_REQUEST_MODELDEF
  on a UDP command port and streams frames with camera timestamps, in NatNet 3.0, 3.1, 4.0 or 4.1.
"""
from __future__ import annotations

import os
import select
import socket
import threading
import time
import tty
from pathlib import Path

from minicity_hardware import natnet, vesc


class VescEmulator:
    """A VESC on a pty reachable through the symlink ``link`` (as udev's /dev/vesc would be).

    ``firmware`` (major, minor) is the version it reports and whose COMM_GET_VALUES layout it answers in; a
    version no layout covers answers in the newest layout with four more bytes, as a future firmware might;
    None: a device that never answers COMM_FW_VERSION. Set ``firmware`` (and ``telemetry``) between
    ``disconnect`` and ``connect`` to plug in another VESC; ``reply_layout`` (a vesc.ValuesLayout) makes it
    answer COMM_GET_VALUES in another layout than its firmware's, as a VESC misreporting its version would.
    The motor follows the commands at once: ERPM = the set ERPM, ``erpm_per_duty`` x duty, ``erpm_per_amp`` x
    current, 0 when braking."""

    def __init__(self, link, firmware=(6, 2), hardware="60"):
        self.link = Path(link)
        self.firmware = firmware
        self.hardware = hardware
        self.reply_layout = None
        self.packets = []          # (monotonic receive time, command id, value)
        self.erpm = 0.0
        self.duty = 0.0
        self.erpm_per_duty = 38000.0   # the F1/10 VESC recording's ERPM per unit duty at 11.6 V
        self.erpm_per_amp = 1000.0
        self.telemetry = {"voltage_input": 12.3, "temperature_pcb": 31.5, "temperature_motor": 28.5,
                          "temperature_mos": (31.0, 31.5, 32.0), "current_motor": 3.5, "current_input": 1.25,
                          "displacement": -1951, "distance_traveled": 44155, "fault_code": 0}
        self._lock = threading.Lock()
        self._thread = None
        self._fds = None
        self._stop = threading.Event()

    def connect(self) -> None:
        master, slave = os.openpty()
        tty.setraw(slave)
        self._fds = (master, slave)
        if self.link.is_symlink() or self.link.exists():
            self.link.unlink()
        self.link.symlink_to(os.ttyname(slave))
        self._stop.clear()
        self._thread = threading.Thread(target=self._serve, args=(master,), daemon=True)
        self._thread.start()

    def disconnect(self) -> None:
        """The cable is pulled: the device node disappears and the open port fails."""
        self._stop.set()
        if self._thread is not None:
            self._thread.join(2.0)
        if self.link.is_symlink():
            self.link.unlink()
        for fd in self._fds or ():
            os.close(fd)
        self._fds = None

    def commands(self, since: float = 0.0, kind: int | None = None) -> list:
        """The packets received since ``since`` of ``kind``; without a kind, the motor and servo commands."""
        requests = (vesc.COMM_GET_VALUES, vesc.COMM_FW_VERSION)
        with self._lock:
            return [p for p in self.packets if p[0] >= since
                    and (p[1] == kind if kind is not None else p[1] not in requests)]

    def _reply(self, cmd: int):
        """The payload the firmware answers ``cmd`` with, or None."""
        if cmd == vesc.COMM_FW_VERSION and self.firmware is not None:
            return vesc.encode_fw_version(self.firmware[0], self.firmware[1], self.hardware, bytes(range(12)))
        if cmd != vesc.COMM_GET_VALUES:
            return None
        layout = self.reply_layout or (vesc.layout_for(self.firmware) if self.firmware is not None else None)
        values = dict(self.telemetry, speed=self.erpm, duty_cycle=self.duty)
        if layout is None:
            return vesc.encode_values(values, vesc.LAYOUTS[-1]) + bytes(4)
        return vesc.encode_values(values, layout)

    def _serve(self, master: int) -> None:
        parser = vesc.FrameParser()
        while not self._stop.is_set():
            if not select.select([master], [], [], 0.05)[0]:
                continue
            try:
                data = os.read(master, 4096)
            except OSError:
                return
            now = time.monotonic()
            for payload in parser.feed(data):
                cmd, value = vesc.decode_command(payload)
                with self._lock:
                    self.packets.append((now, cmd, value))
                if cmd == vesc.COMM_SET_RPM:
                    self.erpm = value
                elif cmd == vesc.COMM_SET_DUTY:
                    self.erpm = value * self.erpm_per_duty
                elif cmd == vesc.COMM_SET_CURRENT:
                    self.erpm = value * self.erpm_per_amp
                elif cmd == vesc.COMM_SET_CURRENT_BRAKE:
                    self.erpm = 0.0
                self.duty = max(-0.95, min(0.95, self.erpm / self.erpm_per_duty))
                reply = self._reply(cmd)
                if reply is not None:
                    try:
                        os.write(master, vesc.frame(reply))
                    except OSError:
                        return


class MotiveEmulator:
    """Motive's NatNet server on a local UDP command port, for tests and bring-up without Motive.

    Answers NAT_CONNECT with NAT_SERVERINFO of ``version`` (settable while running, as when Motive's
    streaming setting changes) and NAT_REQUEST_MODELDEF with NAT_MODELDEF of ``rigid_bodies`` (name ->
    streaming id), anything else with NAT_UNRECOGNIZED_REQUEST; :meth:`send` streams a frame of that
    version whose camera mid-exposure lies ``latency`` s before its transmission, in a ``clock_hz``
    clock. Unicast: frames go to every client that sent NAT_CONNECT, as Motive's unicast does;
    ``multicast=(group, port)``: to that group.
    """

    def __init__(self, version=(4, 1), rigid_bodies=None, host: str = "127.0.0.1", command_port: int = 0,
                 multicast=None, data_port: int = 1511, latency: float = 0.005, clock_hz: int = 10_000_000,
                 app_version=(3, 1, 0, 0)):
        self.version, self.latency, self.clock_hz, self.app_version = tuple(version), latency, clock_hz, app_version
        self.rigid_bodies = dict(rigid_bodies or {})
        self.multicast = multicast
        self.data_port = multicast[1] if multicast else data_port
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        self.sock.bind((host, command_port))
        self.sock.setsockopt(socket.IPPROTO_IP, socket.IP_MULTICAST_IF, socket.inet_aton(host))
        self.sock.setsockopt(socket.IPPROTO_IP, socket.IP_MULTICAST_TTL, 1)
        self.command_port = self.sock.getsockname()[1]
        self.clients, self.requests = [], []      # addresses that connected; (message id, address) received
        self.frame_number = 0
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._serve, daemon=True)
        self._thread.start()

    def server_info(self) -> natnet.ServerInfo:
        group = self.multicast[0] if self.multicast else "239.255.42.99"
        return natnet.ServerInfo("Motive", tuple(self.app_version), tuple(self.version[:2]) + (0, 0), self.clock_hz,
                                 self.data_port, self.multicast is not None, group)

    def _serve(self) -> None:
        while not self._stop.is_set():
            if not select.select([self.sock], [], [], 0.05)[0]:
                continue
            try:
                packet, address = self.sock.recvfrom(65536)
            except OSError:
                return
            message = natnet.message_id(packet)
            self.requests.append((message, address))
            if message == natnet.NAT_CONNECT:
                if address not in self.clients:
                    self.clients.append(address)
                reply = natnet.encode_server_info(self.server_info())
            elif message == natnet.NAT_REQUEST_MODELDEF:
                reply = natnet.encode_model_definitions(self.rigid_bodies, self.version)
            else:
                reply = natnet.NAT_UNRECOGNIZED_REQUEST.to_bytes(2, "little") + bytes(2)
            try:
                self.sock.sendto(reply, address)
            except OSError:
                return

    def send(self, bodies, models_changed: bool = False) -> None:
        """``bodies``: [natnet.RigidBody] in Motive's coordinates, as one frame to every receiver."""
        self.frame_number += 1
        transmit = int(time.monotonic() * self.clock_hz)
        mid = transmit - int(round(self.latency * self.clock_hz))
        packet = natnet.encode_frame(self.frame_number, bodies, self.version, (mid, (mid + transmit) // 2, transmit),
                                     models_changed)
        for address in ([self.multicast] if self.multicast else list(self.clients)):
            self.sock.sendto(packet, address)

    def close(self) -> None:
        self._stop.set()
        self._thread.join(timeout=1.0)
        self.sock.close()
