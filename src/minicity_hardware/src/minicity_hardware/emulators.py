"""Device emulators that speak the real protocols, for tests and bring-up without the car.

- :class:`VescEmulator`: a pseudo-terminal that behaves as a VESC on a serial port (decodes every packet
  the driver sends, answers COMM_GET_VALUES); it can vanish and come back like an unplugged USB cable.
- :class:`NatNetSender`: sends NatNet frame-of-data packets over UDP like Motive's data stream.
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
    """A VESC on a pty reachable through the symlink ``link`` (as udev's /dev/vesc would be)."""

    def __init__(self, link):
        self.link = Path(link)
        self.packets = []          # (monotonic receive time, command id, value)
        self.erpm = 0.0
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
        with self._lock:
            return [p for p in self.packets if p[0] >= since and (kind is None or p[1] == kind)
                    and p[1] != vesc.COMM_GET_VALUES]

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
                elif cmd == vesc.COMM_SET_CURRENT_BRAKE:
                    self.erpm = 0.0
                elif cmd == vesc.COMM_GET_VALUES:
                    reply = vesc.encode_values({"speed": self.erpm, "voltage_input": 12.3, "temperature_pcb": 31.5,
                                                "duty_cycle": self.erpm / 40000.0})
                    try:
                        os.write(master, vesc.frame(reply))
                    except OSError:
                        return


class NatNetSender:
    """Sends frame-of-data packets to ``(host, port)`` over UDP (unicast or a multicast group)."""

    def __init__(self, host: str = "127.0.0.1", port: int = 1511, version=(3, 1)):
        self.address = (host, port)
        self.version = version
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.setsockopt(socket.IPPROTO_IP, socket.IP_MULTICAST_TTL, 1)
        self.frame_number = 0

    def send(self, bodies) -> None:
        """``bodies``: [natnet.RigidBody] in Motive's coordinates."""
        self.frame_number += 1
        self.sock.sendto(natnet.encode_frame(self.frame_number, bodies, self.version), self.address)

    def close(self) -> None:
        self.sock.close()
