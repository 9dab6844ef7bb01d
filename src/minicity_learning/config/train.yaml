# Hyper-parameters of `minicity train` (FailureNet networks and MLP baselines) and of the
# threshold baselines fitted by `minicity evaluate`. A model's resolved config is `common`
# overlaid with its entry under `models`; the resolved config is saved beside the weights.

common:
  seed: 0               # RNG seed for torch / numpy (weight init, batch order); int
  restarts: 2           # train from seeds seed..seed+restarts-1, keep the best on the VAL split (same criterion as early stopping); int
  epochs: 300           # maximum number of epochs; int
  batch_size: 128       # windows per optimizer step; int
  lr: 1.0e-3            # Adam learning rate; 1
  weight_decay: 0.0     # Adam L2 weight decay; 1
  grad_clip: 1.0        # max gradient 2-norm per step (0 = off); 1
  patience: 15          # early stopping: epochs without a better val score before stopping; int
  early_stopping: val_loss  # val_loss (lower is better) or val_accuracy (higher, ties -> lower loss)
  num_threads: 2        # torch CPU threads (the machine has 2 cores); int
  deterministic: true   # torch.use_deterministic_algorithms: bitwise-reproducible on CPU; bool
  class_balance: true   # weight the BCE so safe and unsafe windows count the same in total (4 failure modes vs 1 nominal); bool
  anchor: lane          # preprocessing frame: lane (Frenet: travelled, lateral offset, heading error on the HD map),
                        # world (x, y as observed, as in the paper), or the `last`/`first` pose's frame
  progress: true        # tqdm progress bar with loss / accuracy; bool

models:
  lstm:                 # FailureNet-LSTM: LSTM(3, hidden) -> decoder MLP -> 1; 26,049 params
    hidden_size: 64     # LSTM state size; int
    decoder: [64, 64]   # hidden widths of the ReLU MLP decoder on h_T; list of int
    dropout: 0.0        # dropout between decoder layers; 1
  gru:                  # FailureNet-GRU: GRU(3, hidden) -> same decoder; 21,633 params
    hidden_size: 64
    decoder: [64, 64]
    dropout: 0.0
  cfc:                  # FailureNet-CfC: ncps CfC(3, AutoNCP(units, motor_neurons)) -> Linear(motor, 1); 1,953 params
    units: 28           # NCP neurons (inter + command + motor); int
    motor_neurons: 16   # NCP motor (output) neurons; int
    wiring_seed: 22222  # seed of the AutoNCP random sparsity pattern (ncps default); int
    lr: 5.0e-3          # CfC trains best with a larger learning rate; 1
  mlp:                  # MLP on the 3L concatenated local-frame poses: 60-64-64-1; 8,129 params
    hidden: [64, 64]    # hidden widths; list of int
    dropout: 0.1        # dropout after each hidden layer; 1
  speed-mlp:            # Speed + MLP: L speeds (m/s) -> 64-64-1; 5,569 params
    hidden: [64, 64]
    dropout: 0.1
  fft-mlp:              # FFT + MLP: |rfft| modes 1..L/2 of local x, y, yaw (30) -> 64-64-1; 6,209 params
    hidden: [64, 64]
    dropout: 0.1

baselines:              # thresholds are grid-searched on the val split (mean and max both tried)
  speed-threshold: {}
  fft-threshold:
    first_mode: 2       # lowest rfft mode used (0 = DC); modes first_mode..L/2; int
  kalman:               # 6-state constant-velocity Kalman filter (x, y, theta, vx, vy, vtheta)
    q_xy: 0.01          # white-acceleration process noise density of x, y; m^2/s^3
    q_theta: 0.1        # same for theta; rad^2/s^3
    r_xy: 0.01          # measurement noise variance of x, y (sets how much the filter smooths); m^2
    r_theta: 0.01       # measurement noise variance of theta; rad^2
