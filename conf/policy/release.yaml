# the authors' release (d3rlpy BC), which produced the paper's table: MLP(256, 256) + ReLU, a tanh output onto
# the demonstrations' action range
name: release
hidden: [256, 256]
activation: relu
tanh_output: true
