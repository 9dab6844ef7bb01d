"""The one rule for a raw pose after the last accepted one: reset, drop, bridge or accept.

Shared by the detector's windows (:mod:`intersection_manager.windows`, offline and online) and the
car's mocap localization (:mod:`minicity_autonomy.localization`), so a mocap outlier or identity
swap is dropped the same way wherever poses are consumed.
"""
ACCEPT, BRIDGE, RESET, IMPLAUSIBLE = "accept", "bridge", "reset", "implausible_jump"


def gap_rule(dt: float, dist: float, max_gap_s: float, bridge_gap_s: float, max_plausible_speed_mps: float) -> str:
    """What a raw pose ``dt`` s (> 0) after and ``dist`` m from the last accepted one does:
    RESET (a new segment starts at it), IMPLAUSIBLE (dropped), BRIDGE (a dropout interpolated
    across) or ACCEPT. The reset comes first so a car seen again elsewhere after a long gap is kept."""
    if dt > bridge_gap_s:
        return RESET
    if dist > max_plausible_speed_mps * dt:
        return IMPLAUSIBLE
    if dt > max_gap_s:
        return BRIDGE
    return ACCEPT
