# resolved training config of gru.safetensors (data sha256 3e58e2ff1542096eca6a331be4fda3198d9641efc8769c5413bbb440a62757e1)
seed: 0
restarts: 2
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
hidden_size: 64
decoder:
- 64
- 64
dropout: 0.0
kind: gru
