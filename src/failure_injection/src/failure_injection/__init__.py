"""Failure modes of the FailureNet paper injected into a MiniCity car, teleop, ground-truth labels."""
