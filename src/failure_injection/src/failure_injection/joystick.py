"""Linux joystick API reader (``/dev/input/js*``), for when the ROS ``joy`` driver is not installed.

Each event is the kernel's ``struct js_event``: u32 time (ms), s16 value, u8 type, u8 number;
type bit 0x01 = button, 0x02 = axis, 0x80 = initial state. Axes are scaled to [-1, 1] with the
``joy`` package's sign convention (stick up / left positive).
"""
import struct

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
