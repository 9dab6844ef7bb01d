# resolved training config of gru.safetensors (data sha256 7c29e9dab946a0c610c3e2fb293d1c09fe217f906eb905f5745fe0da2244db5f)
seed: 0
epochs: 300
batch_size: 128
lr: 0.001
weight_decay: 0.0
grad_clip: 1.0
patience: 15
early_stopping: val_loss
num_threads: 2
deterministic: true
class_balance: true
anchor: lane
progress: false
restarts: 1
kind: gru
hidden_size: 64
decoder:
- 64
- 64
dropout: 0.0
