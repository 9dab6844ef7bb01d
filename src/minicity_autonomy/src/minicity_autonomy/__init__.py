"""Onboard autonomy of a MiniCity car: lane detection, planning, control, command arbitration."""
