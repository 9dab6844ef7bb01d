"""Linux joystick API reader (``/dev/input/js*``), for when the ROS ``joy`` driver is not installed.

The device is chosen by path or by name (:func:`resolve_device`, from sysfs); an evdev path of a
joystick is mapped to its joystick-API node.

Each event is the kernel's ``struct js_event``: u32 time (ms), s16 value, u8 type, u8 number;
type bit 0x01 = button, 0x02 = axis, 0x80 = initial state. Axes are scaled to [-1, 1] with the
``joy`` package's sign convention (stick up / left positive).
"""
import struct
from dataclasses import dataclass

JS_EVENT = struct.Struct("<IhBB")
JS_EVENT_BUTTON, JS_EVENT_AXIS, JS_EVENT_INIT = 0x01, 0x02, 0x80


class JoystickState:
    """Axes and buttons of one joystick, updated from raw js_event bytes."""

    def __init__(self, n_axes: int = 8, n_buttons: int = 11):
        self.axes = [0.0] * n_axes
        self.buttons = [0] * n_buttons
        self._partial = b""

    def feed(self, data: bytes) -> int:
        """Apply every complete event in ``data`` (partial events are kept for the next call)."""
        data = self._partial + data
        n = len(data) // JS_EVENT.size
        for k in range(n):
            _, value, kind, number = JS_EVENT.unpack_from(data, k * JS_EVENT.size)
            kind &= ~JS_EVENT_INIT
            if kind == JS_EVENT_AXIS:
                if number >= len(self.axes):
                    self.axes.extend([0.0] * (number + 1 - len(self.axes)))
                self.axes[number] = -value / 32767.0 if value != -32768 else 1.0
            elif kind == JS_EVENT_BUTTON:
                if number >= len(self.buttons):
                    self.buttons.extend([0] * (number + 1 - len(self.buttons)))
                self.buttons[number] = 1 if value else 0
        self._partial = data[n * JS_EVENT.size:]
        return n


def encode_event(kind: int, number: int, value: int, time_ms: int = 0) -> bytes:
    """One js_event as the kernel writes it (used by tests and device simulators)."""
    return JS_EVENT.pack(time_ms, value, kind, number)


# ---------------------------------------------------------------------- device selection
SYSFS_INPUT = "/sys/class/input"


@dataclass
class JoyReaderParams:
    """Parameters of the joy_reader node (config/joy_reader.yaml)."""
    device: str = "/dev/input/js0"     # joystick-API path, an evdev path of a joystick, or its name
    rate: float = 50.0                 # Hz, Joy publishing rate
    retry: float = 1.0                 # s, between attempts to (re)open the device
    sysfs_dir: str = SYSFS_INPUT       # where the kernel lists input devices
    input_dir: str = "/dev/input"      # their device nodes

    def validate(self, origin: str) -> None:
        if not isinstance(self.device, str) or not self.device:
            raise ValueError(f"{origin}: 'device' must be a joystick path or name, got {self.device!r}")
        for key in ("rate", "retry"):
            value = getattr(self, key)
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not value > 0 or value == float("inf"):
                raise ValueError(f"{origin}: '{key}' must be a positive number, got {value!r}")


def list_joysticks(sysfs_dir=SYSFS_INPUT, dev_dir="/dev/input") -> list:
    """[(name, joystick-API path, evdev path or "")] of the joysticks the kernel shows in ``sysfs_dir``.

    Each input device appears in sysfs as ``jsN`` (the joystick API this reader speaks) and ``eventM``
    (evdev) entries whose ``device`` link points at the same input device with its ``name``.
    """
    from pathlib import Path
    root = Path(sysfs_dir)
    by_device = {}
    for entry in sorted(root.glob("js*")) + sorted(root.glob("event*")):
        device = (entry / "device").resolve()
        name_file = device / "name"
        name = name_file.read_text().strip() if name_file.is_file() else "?"
        slot = by_device.setdefault(str(device), {"name": name, "js": "", "event": ""})
        slot["js" if entry.name.startswith("js") else "event"] = str(Path(dev_dir) / entry.name)
    return [(d["name"], d["js"], d["event"]) for d in by_device.values() if d["js"]]


def resolve_device(spec: str, sysfs_dir=SYSFS_INPUT, dev_dir="/dev/input") -> str:
    """The joystick-API path for ``spec``: a js path, an evdev path of a joystick, or a joystick name.

    An evdev node (``/dev/input/eventN``, ``...-event-joystick``) is mapped to the ``jsN`` node of the
    same device: this reader speaks the joystick API, whose 8-byte events differ from evdev's 24-byte ones.
    """
    import os
    from pathlib import Path
    joysticks = list_joysticks(sysfs_dir, dev_dir)
    present = "; ".join(f"'{n}' at {js}" + (f" (evdev {ev})" if ev else "") for n, js, ev in joysticks) or "none"
    spec = str(spec).strip()
    if spec.startswith("/"):
        if not Path(spec).exists():
            raise ValueError(f"joystick device {spec} does not exist; joysticks present: {present}")
        base = Path(os.path.realpath(spec)).name
        if base.startswith("js"):
            return spec
        if base.startswith("event"):
            for _, js, ev in joysticks:
                if ev and Path(ev).name == base:
                    return js
            raise ValueError(f"{spec} is an evdev node, not a joystick with a joystick-API twin "
                             f"(load the joydev module: modprobe joydev); joysticks present: {present}")
        return spec                      # a FIFO or other stream of js_events (replays, tests)
    exact = [js for n, js, _ in joysticks if n.lower() == spec.lower()]
    partial = [js for n, js, _ in joysticks if spec.lower() in n.lower()]
    if len(exact) == 1 or (not exact and len(partial) == 1):
        return (exact or partial)[0]
    what = "several joysticks match" if len(exact or partial) > 1 else "no joystick named"
    raise ValueError(f"{what} {spec!r}; joysticks present: {present}")
