# appendix D.3: MLP(64, 64) + ReLU, a linear output
name: mlp64
hidden: [64, 64]
activation: relu
tanh_output: false
