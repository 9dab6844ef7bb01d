"""Intelligent intersection: reservations, FailureNet and baselines on mocap poses, warnings."""
