# `minicity dataset` settings of the detection benchmark's training data (scripts/benchmark.sh):
# the keys of minicity_learning config/dataset.yaml; every key not given keeps its default there.
map_name: city                                        # the city map's intersection filter
split_fractions: {train: 0.8, val: 0.2, test: 0.0}    # -, runs; the test split is its own data set
