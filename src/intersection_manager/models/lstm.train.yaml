# resolved training config of lstm.safetensors (data sha256 55c1da5ea566fc30cccb97e005a66797a83588c44e2746ebd5f7ad22279e0713)
seed: 0
epochs: 60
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
kind: lstm
