# `minicity dataset` settings of the detection benchmark's selection data (scripts/benchmark.sh):
# generated like the test data (mid-run onsets, severities 0.05-1.0, the unseen steering_bias
# variant) with its own seed; every run is val data: the streaming alarms are calibrated and the
# deployed detector is chosen here, so the test split is scored once, afterwards.
map_name: city
split_fractions: {train: 0.0, val: 1.0, test: 0.0}    # -, runs
