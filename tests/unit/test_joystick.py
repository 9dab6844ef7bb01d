from failure_injection.joystick import JS_EVENT_AXIS, JS_EVENT_BUTTON, JS_EVENT_INIT, JoystickState, encode_event


def test_events_update_axes_and_buttons_with_joy_sign_convention():
    js = JoystickState(n_axes=4, n_buttons=6)
    data = (encode_event(JS_EVENT_AXIS | JS_EVENT_INIT, 1, 0) + encode_event(JS_EVENT_AXIS, 1, -32767)
            + encode_event(JS_EVENT_AXIS, 3, 16384) + encode_event(JS_EVENT_BUTTON, 4, 1))
    assert js.feed(data) == 4
    assert js.axes[1] == 1.0               # stick pushed up (kernel negative) -> +1 like the joy driver
    assert abs(js.axes[3] + 0.5) < 1e-3
    assert js.buttons[4] == 1


def test_partial_events_are_kept_until_complete():
    js = JoystickState()
    ev = encode_event(JS_EVENT_BUTTON, 2, 1)
    assert js.feed(ev[:5]) == 0 and js.buttons[2] == 0
    assert js.feed(ev[5:]) == 1 and js.buttons[2] == 1


def test_unknown_indices_grow_the_state():
    js = JoystickState(n_axes=2, n_buttons=2)
    js.feed(encode_event(JS_EVENT_BUTTON, 9, 1) + encode_event(JS_EVENT_AXIS, 5, 32767))
    assert len(js.buttons) == 10 and js.buttons[9] == 1
    assert len(js.axes) == 6 and abs(js.axes[5] + 1.0) < 1e-4
