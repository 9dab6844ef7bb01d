# Hyper-parameters of `minicity train-stream` (streaming FailureNet: intersection_manager.streaming)
# and of the CUSUM alarm's calibration on the val split's nominal driving.

seed: 0                   # RNG seed (weights, chunk offsets, batch order); int
epochs: 60                # maximum number of epochs; int
patience: 8               # early stopping: epochs without a lower val loss; int
chunk_s: 60.0             # truncated backpropagation: tracks are cut into chunks this long, at a random offset per epoch; s
batch_size: 32            # chunks per optimizer step; int
lr: 3.0e-3                # Adam learning rate; 1
grad_clip: 1.0            # max gradient 2-norm per step (0 = off); 1
num_threads: 2            # torch CPU threads; int
earliness_gain: 2.0       # a failing step's weight is 1 + gain * exp(-time since onset / earliness_tau_s): early correct flags count more; 1
earliness_tau_s: 10.0     # s
smoothness: 0.5           # weight of the mean |p_k - p_k-1| between steps of one label: flip-flopping costs; 1
hidden_size: 64           # LSTM / GRU state size; int
units: 28                 # CfC: NCP neurons; int
motor_neurons: 16         # CfC: NCP motor neurons; int
wiring_seed: 22222        # CfC: AutoNCP sparsity seed; int
target_false_alarms_per_hour: 0.5   # the alarm's threshold gives at most this many alarms per nominal car-hour on the val split; 1/h
drifts: [-1.0, 0.0, 1.0, 2.0, 3.0, 4.0, 5.0, 6.0]   # CUSUM drifts tried (logit units); the one with the shortest median val delay is kept
progress: true            # tqdm progress bar; bool
watch_radius_m: null      # tracks are cut to the stretches within this distance of each intersection box, as the intersection computers watch them; null: failure_detector.yaml's watch_radius_m, 0: whole tracks; m
