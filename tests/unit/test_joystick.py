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


def fake_sysfs(root, devices):
    """A /sys/class/input-like tree: {input device: (name, [entries])}, entries jsN/eventN -> device."""
    sys_dir, dev_dir = root / "sys", root / "dev"
    sys_dir.mkdir()
    dev_dir.mkdir()
    for k, (name, entries) in enumerate(devices):
        dev = root / "devices" / f"input{k}"
        dev.mkdir(parents=True)
        (dev / "name").write_text(name + "\n")
        for entry in entries:
            (sys_dir / entry).mkdir()
            (sys_dir / entry / "device").symlink_to(dev)
            (dev_dir / entry).write_bytes(b"")
    return str(sys_dir), str(dev_dir)


def test_device_by_name_path_and_evdev_twin(tmp_path):
    from failure_injection.joystick import list_joysticks, resolve_device
    sys_dir, dev_dir = fake_sysfs(tmp_path, [("Logitech Gamepad F710", ["js0", "event3"]),
                                             ("AT Translated Set 2 keyboard", ["event0"]),
                                             ("Sony Interactive Entertainment Wireless Controller", ["js1", "event7"])])
    assert [n for n, _, _ in list_joysticks(sys_dir, dev_dir)] == ["Logitech Gamepad F710",
                                                                   "Sony Interactive Entertainment Wireless Controller"]
    assert resolve_device("Logitech Gamepad F710", sys_dir, dev_dir) == f"{dev_dir}/js0"
    assert resolve_device("wireless controller", sys_dir, dev_dir) == f"{dev_dir}/js1"     # unique substring
    assert resolve_device(f"{dev_dir}/event3", sys_dir, dev_dir) == f"{dev_dir}/js0"       # car.launch's old example
    assert resolve_device(f"{dev_dir}/js1", sys_dir, dev_dir) == f"{dev_dir}/js1"


def test_unknown_joystick_error_lists_the_present_ones(tmp_path):
    import pytest
    from failure_injection.joystick import resolve_device
    sys_dir, dev_dir = fake_sysfs(tmp_path, [("Logitech Gamepad F710", ["js0", "event3"]),
                                             ("AT Translated Set 2 keyboard", ["event0"])])
    for spec, words in (("Xbox", ["no joystick named 'Xbox'", "'Logitech Gamepad F710' at", "js0"]),
                        (f"{dev_dir}/event0", ["evdev node", "joydev", "Logitech"]),
                        ("/dev/input/js9_missing", ["does not exist", "Logitech"])):
        with pytest.raises(ValueError) as err:
            resolve_device(spec, sys_dir, dev_dir)
        for word in words:
            assert word in str(err.value)


def test_joy_reader_yaml_documents_exactly_the_node_parameters(tmp_path):
    import dataclasses
    from pathlib import Path

    import pytest
    import yaml

    from failure_injection.joystick import JoyReaderParams
    from minicity_common.params import load_params_yaml

    path = Path(__file__).resolve().parents[2] / "src" / "failure_injection" / "config" / "joy_reader.yaml"
    assert set(yaml.safe_load(path.read_text())) == {f.name for f in dataclasses.fields(JoyReaderParams)}
    assert load_params_yaml(JoyReaderParams, path) == JoyReaderParams()
    bad = tmp_path / "joy_reader.yaml"
    bad.write_text("rate: 0\n")
    with pytest.raises(ValueError, match=r"joy_reader\.yaml.*rate"):
        load_params_yaml(JoyReaderParams, bad)
    bad.write_text("devcie: /dev/input/js1\n")
    with pytest.raises(ValueError, match="devcie"):
        load_params_yaml(JoyReaderParams, bad)
