"""Failure profiles: per-mode parameter RANGES that each run draws from (domain randomization).

A profile is ``config/profiles/<name>.yaml``::

    mode: periodic                 # one of failure_injection.modes.MODES
    description: free text
    collision_avoidance: false     # keep distance to perceived cars ahead
    ignore_traffic_rules: true     # drive through stop lines / warnings
    severity: [0.4, 0.8]           # per-run draw range of the severity s (default [0, 1])
    parameters:                    # name: [low, high] (uniform draw), a number (fixed) or a scale
      desired_speed: [0.27, 0.33]
      steering_amplitude: {subtle: 0.05, gross: 0.30}   # severity-scaled

Severity: each run draws one s ~ U[severity] (0 = subtle, barely visible; 1 = gross) and every
severity-scaled parameter takes ``subtle + s * (gross - subtle)``; s is recorded among the drawn
parameters as ``severity`` (unit "-", :data:`SEVERITY`). A caller may fix s or draw it from another
range (:func:`draw_parameters`' ``severity``), e.g. a training range above a test range. A profile
without severity-scaled parameters (nominal) has no severity and records none.

Parameter names, units and the bounds a profile may use are in :data:`PARAMETERS`; anything else,
or a value outside the bounds (for a scale: either endpoint), is a ValueError naming the file and
the parameter. Parameters a profile does not list keep the library defaults.
"""
import os
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from failure_injection.modes import MODES, is_unsafe
from minicity_common.params import read_yaml_mapping

PROFILES_DIR = Path(__file__).resolve().parents[2] / "config" / "profiles"

# name: (unit, lowest allowed, highest allowed, meaning)
PARAMETERS = {
    # planner
    "desired_speed": ("m/s", 0.05, 1.0, "planner's nominal desired speed (0.3 nominal, 0.5 speeding)"),
    # controller
    "steering_gain": ("-", 0.5, 2.0, "pure-pursuit steering gain"),
    "lookahead_time": ("s", 0.0, 2.0, "pure-pursuit lookahead growth with speed"),
    "speed_kp": ("(m/s)/(m/s)", 0.0, 2.0, "speed PI proportional gain"),
    "speed_ki": ("(m/s)/m", 0.0, 2.0, "speed PI integral gain"),
    # noisy driver (periodic control failure; small white noise for nominal runs)
    "steering_amplitude": ("rad", 0.0, 0.42, "A_delta, periodic steering noise amplitude"),
    "steering_period": ("s", 0.5, 20.0, "T_delta, periodic steering noise period"),
    "speed_noise_low": ("m/s", -0.3, 0.3, "a, lower bound of the held speed noise A_v"),
    "speed_noise_high": ("m/s", -0.3, 0.5, "b, upper bound of the held speed noise A_v"),
    "speed_hold": ("s", 0.2, 20.0, "T_v, hold time of each speed noise draw"),
    "steering_noise_std": ("rad", 0.0, 0.1, "white steering noise per command"),
    "speed_noise_std": ("m/s", 0.0, 0.1, "white speed noise per command"),
    "steering_bias": ("rad", -0.3, 0.3, "constant steering offset on the controller output (+ left)"),
    # lane detection offset
    "lane_offset": ("m", -0.25, 0.25, "s_bar, lateral shift of each outer lane line (+ left); centreline moves ~s_bar/2"),
    # synthetic reckless driver (manual mode in SIL)
    "reckless_reaction_delay": ("s", 0.0, 1.5, "delay between a steering decision and the car"),
    "reckless_steering_gain": ("-", 0.5, 4.0, "over-steer factor on pure-pursuit geometry"),
    "reckless_lookahead": ("m", 0.2, 2.0, "how far down the road the driver looks"),
    "reckless_steering_update_period": ("s", 0.05, 2.0, "stick sample-and-hold period"),
    "reckless_steering_jitter": ("rad", 0.0, 0.3, "std of the error on each stick update"),
    "reckless_throttle_base": ("m/s", 0.1, 1.0, "base speed"),
    "reckless_burst_rate": ("1/s", 0.0, 5.0, "rate of throttle bursts"),
    "reckless_burst_duration": ("s", 0.0, 5.0, "duration of a throttle burst"),
    "reckless_burst_amplitude": ("m/s", 0.0, 0.8, "maximum extra speed of a burst"),
    "reckless_lift_amplitude": ("m/s", 0.0, 0.5, "maximum throttle lift between bursts"),
}
FLAGS = ("collision_avoidance", "ignore_traffic_rules")
# the drawn severity, recorded with the parameters (not a profile parameter itself)
SEVERITY = ("-", 0.0, 1.0, "failure severity s of the run: 0 subtle, 1 gross")
DEFAULT_SEVERITY = (0.0, 1.0)
SCALE_KEYS = ("subtle", "gross")


@dataclass
class Profile:
    name: str
    mode: str
    path: str
    parameters: dict  # name -> (low, high) of the plain (not severity-scaled) parameters; low == high: fixed
    collision_avoidance: bool = True
    ignore_traffic_rules: bool = False
    description: str = ""
    scales: dict = field(default_factory=dict)  # name -> (subtle, gross), severity-scaled parameters
    severity: tuple = None  # (low, high) per-run draw range of s; None without scales
    order: tuple = ()  # every parameter name in file order (the order of the rng draws)

    @property
    def unsafe(self) -> bool:
        return is_unsafe(self.mode)


def available_profiles() -> list:
    return sorted(p.stem for p in PROFILES_DIR.glob("*.yaml"))


def _resolve(name_or_path) -> Path:
    p = Path(str(name_or_path)).expanduser()
    if p.suffix in (".yaml", ".yml") or len(p.parts) > 1:
        if not p.is_file():
            raise FileNotFoundError(f"failure profile file not found: {p}")
        return p
    path = PROFILES_DIR / f"{name_or_path}.yaml"
    if not path.is_file():
        raise ValueError(f"unknown failure profile {str(name_or_path)!r}; available: {', '.join(available_profiles())} "
                         f"(in {PROFILES_DIR}), or pass a path to a profile yaml")
    return path


def load_profile(name_or_path) -> Profile:
    """Load and validate a profile by name (config/profiles/<name>.yaml) or path."""
    path = _resolve(name_or_path)
    doc = read_yaml_mapping(path, "failure profile")
    unknown = sorted(set(doc) - {"mode", "description", "severity", "parameters", *FLAGS})
    if unknown:
        raise ValueError(f"{path}: unknown key(s) {unknown}; expected mode, description, severity, parameters, "
                         f"{', '.join(FLAGS)}")
    mode = doc.get("mode")
    if mode not in MODES:
        raise ValueError(f"{path}: mode {mode!r} is not one of {', '.join(MODES)}")
    unsafe = is_unsafe(mode)
    flags = {"collision_avoidance": not unsafe, "ignore_traffic_rules": unsafe}  # paper: failing cars lose both
    for flag in FLAGS:
        if flag in doc:
            if not isinstance(doc[flag], bool):
                raise ValueError(f"{path}: {flag} must be true or false, got {doc[flag]!r}")
            flags[flag] = doc[flag]
    raw = doc.get("parameters") or {}
    if not isinstance(raw, dict):
        raise ValueError(f"{path}: parameters must be a mapping name: [low, high], name: value or "
                         f"name: {{subtle: x, gross: y}}")
    parameters, scales = {}, {}
    for name, spec in raw.items():
        if name not in PARAMETERS:
            raise ValueError(f"{path}: unknown parameter {name!r}; known parameters: {', '.join(PARAMETERS)}")
        unit, lo_ok, hi_ok, _ = PARAMETERS[name]
        if isinstance(spec, dict):
            wrong = sorted(map(str, set(spec) - set(SCALE_KEYS)))
            missing = [k for k in SCALE_KEYS if k not in spec]
            if wrong or missing or not all(_is_number(v) for v in spec.values()):
                why = (f"unknown key(s) {wrong}" if wrong else f"missing {missing}" if missing
                       else "subtle and gross must be numbers")
                raise ValueError(f"{path}: parameter {name}: a severity scale is {{subtle: x, gross: y}} ({unit}); "
                                 f"{why}, got {spec!r}")
            subtle, gross = float(spec["subtle"]), float(spec["gross"])
            for key, v in (("subtle", subtle), ("gross", gross)):
                if not lo_ok <= v <= hi_ok:
                    raise ValueError(f"{path}: parameter {name}: {key} {v} {unit} is outside the allowed "
                                     f"[{lo_ok}, {hi_ok}] {unit}")
            scales[name] = (subtle, gross)
            continue
        if _is_number(spec):
            low = high = float(spec)
        elif isinstance(spec, list) and len(spec) == 2 and all(_is_number(v) for v in spec):
            low, high = float(spec[0]), float(spec[1])
        else:
            raise ValueError(f"{path}: parameter {name}: expected a number, [low, high] or "
                             f"{{subtle: x, gross: y}}, got {spec!r}")
        if low > high:
            raise ValueError(f"{path}: parameter {name}: low {low} > high {high}")
        if low < lo_ok or high > hi_ok:
            raise ValueError(f"{path}: parameter {name}: range [{low}, {high}] {unit} is outside the allowed "
                             f"[{lo_ok}, {hi_ok}] {unit}")
        parameters[name] = (low, high)
    if "severity" in doc:
        if not scales:
            raise ValueError(f"{path}: severity is given but no parameter is severity-scaled "
                             f"({{subtle: x, gross: y}})")
        severity = severity_range(doc["severity"], f"{path}: severity", allow_number=False)
    else:
        severity = DEFAULT_SEVERITY if scales else None
    if "speed_noise_low" in raw and "speed_noise_high" in raw:
        spec = {**parameters, **scales}
        for s in (0.0, 1.0):  # both bounds are linear in s, so checking the ends covers every s
            if _range_at(spec["speed_noise_low"], s, "speed_noise_low" in scales)[1] > \
                    _range_at(spec["speed_noise_high"], s, "speed_noise_high" in scales)[0]:
                raise ValueError(f"{path}: parameters speed_noise_low and speed_noise_high: every draw must give "
                                 f"a <= b, so max(speed_noise_low) must be <= min(speed_noise_high) at every "
                                 f"severity")
    return Profile(path.stem, mode, str(path), parameters, flags["collision_avoidance"],
                   flags["ignore_traffic_rules"], str(doc.get("description", "")), scales, severity, tuple(raw))


def _is_number(v) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool) and np.isfinite(v)


def _range_at(spec, s: float, scaled: bool) -> tuple:
    if scaled:
        v = scaled_value(spec, s)
        return v, v
    return spec


def severity_range(value, origin: str, allow_number: bool = True) -> tuple:
    """(low, high) from a severity number (fixed: low == high) or [low, high] inside [0, 1];
    ValueError naming ``origin`` otherwise."""
    if allow_number and _is_number(value):
        value = (value, value)
    if (isinstance(value, (list, tuple)) and len(value) == 2 and all(_is_number(v) for v in value)
            and 0.0 <= value[0] <= value[1] <= 1.0):
        return float(value[0]), float(value[1])
    expected = "a number in [0, 1] or [low, high]" if allow_number else "[low, high]"
    raise ValueError(f"{origin}: expected {expected} with 0 <= low <= high <= 1 (0 subtle, 1 gross), got {value!r}")


def scaled_value(scale: tuple, s: float) -> float:
    """A severity-scaled parameter at severity ``s``: subtle + s * (gross - subtle)."""
    subtle, gross = scale
    return subtle + s * (gross - subtle)


def draw_parameters(profile: Profile, rng: np.random.Generator, severity=None) -> dict:
    """One run's parameters (seeded), plus ``severity`` (when the profile has a scale) and the flags.

    Ranges are drawn uniformly, in file order; the severity s is drawn where the first
    severity-scaled parameter stands, always with one rng draw, so runs of the same seed differ only
    in the scaled parameters whatever ``severity`` is. ``severity``: None = the profile's own range;
    a number in [0, 1] = fixed; (low, high) = a uniform draw in that range. It is checked but has no
    effect on a profile without severity-scaled parameters (nominal).
    """
    override = None if severity is None else severity_range(severity, f"severity for profile {profile.name}")
    low_s, high_s = override or profile.severity or DEFAULT_SEVERITY
    drawn, s = {}, None
    for name in profile.order or (*profile.parameters, *profile.scales):
        if name in profile.scales:
            if s is None:
                s = float(rng.uniform(low_s, high_s))
            drawn[name] = scaled_value(profile.scales[name], s)
        else:
            low, high = profile.parameters[name]
            drawn[name] = float(rng.uniform(low, high)) if high > low else low
    if s is not None:
        drawn["severity"] = s
    drawn["collision_avoidance"] = profile.collision_avoidance
    drawn["ignore_traffic_rules"] = profile.ignore_traffic_rules
    return drawn


def flat_parameters(drawn: dict) -> tuple:
    """(names, values) sorted by name for the FailureStatus message; booleans become 1.0 / 0.0."""
    names = sorted(drawn)
    return names, [float(drawn[n]) for n in names]
