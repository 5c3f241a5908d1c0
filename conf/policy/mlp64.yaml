# appendix D.3: MLP(64, 64) + ReLU
hidden: [64, 64]
activation: relu
tanh_output: false
