"""The failure manager of one car (``nodes/failure_manager``): which failure is active, drawn from a
profile with a seeded rng, and the guard on switching it at runtime.

ROS 1 has no authentication, so a runtime switch (``set_failure_mode``) is refused unless failure
injection is enabled on the car (``allow_failure_injection``: the SIL, or explicitly on a real car),
and then accepts only the profiles shipped in the package, by name (never a file path). The start-up
profile comes from the launch file (trusted) and may be a path in the SIL; with injection disabled
the car starts and stays nominal.
"""
from dataclasses import dataclass

import numpy as np

from failure_injection.injection import ActiveFailure
from failure_injection.profiles import available_profiles, draw_parameters, load_profile
from minicity_common.params import ParameterError


@dataclass
class FailureManagerParams:
    """The failure_manager node's parameters (config/failure_manager.yaml)."""

    vehicle_id: str = ""
    mode: str = "nominal"
    profile: str = ""
    seed: int = 0
    allow_failure_injection: bool = True

    def validate(self, origin: str):
        for name in ("vehicle_id", "mode", "profile"):
            if not isinstance(getattr(self, name), str):
                raise ParameterError(f"{origin}: '{name}' must be a string, got {getattr(self, name)!r}")
        if isinstance(self.seed, bool) or not isinstance(self.seed, int):
            raise ParameterError(f"{origin}: 'seed' must be an integer, got {self.seed!r}")
        if not isinstance(self.allow_failure_injection, bool):
            raise ParameterError(f"{origin}: 'allow_failure_injection' must be true or false, "
                                 f"got {self.allow_failure_injection!r}")
        if not self.allow_failure_injection and (self.mode != "nominal" or self.profile not in ("", "nominal")):
            raise ParameterError(f"{origin}: mode {self.mode!r} / profile {self.profile!r} asked for, but failure "
                                 f"injection is disabled on this car (allow_failure_injection false; "
                                 f"car.launch: sim:=false without allow_failure_injection:=true)")


class FailureManager:
    def __init__(self, params: FailureManagerParams, vehicle_id: str):
        self.params = params
        self.vehicle_id = params.vehicle_id or vehicle_id
        self.rng = np.random.default_rng(int(params.seed))
        self.active = None
        self.path = None

    def activate(self, mode: str, profile_name_or_path: str = "") -> ActiveFailure:
        """Draw and make active a run of ``mode`` from a profile (default: the mode's own)."""
        profile = load_profile(profile_name_or_path or mode)
        if profile.mode != mode:
            raise ValueError(f"profile {profile.name} is for mode {profile.mode!r}, not {mode!r}")
        self.active = ActiveFailure(self.vehicle_id, mode, profile.name, draw_parameters(profile, self.rng))
        self.path = profile.path
        return self.active

    def start(self) -> ActiveFailure:
        return self.activate(self.params.mode, self.params.profile)

    def request(self, mode: str, profile_name: str) -> ActiveFailure:
        """A runtime switch (the set_failure_mode service); ValueError saying why it is refused."""
        if not self.params.allow_failure_injection:
            raise ValueError("failure injection is disabled on this car (allow_failure_injection false): "
                             "set_failure_mode is refused")
        name = profile_name or mode
        if name not in available_profiles():
            raise ValueError(f"profile {name!r} refused: set_failure_mode accepts only the names of the profiles "
                             f"shipped with failure_injection ({', '.join(available_profiles())}), never a path")
        return self.activate(mode, name)
