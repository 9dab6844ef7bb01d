# `minicity dataset` settings of the detection benchmark's test data (scripts/benchmark.sh):
# generated with another seed, severities below the training range and the unseen steering_bias
# variant; every run is test data.
map_name: city
split_fractions: {train: 0.0, val: 0.0, test: 1.0}    # -, runs
