"""Offline learning and data for FailureNet: bag I/O, datasets, training, evaluation."""
