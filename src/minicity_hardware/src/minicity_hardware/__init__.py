"""Drivers of a real MiniCity car: camera, VESC motor controller, OptiTrack NatNet client, calibration."""
