# the authors' release (d3rlpy BC): MLP(256, 256) + ReLU with a tanh output onto the action box
hidden: [256, 256]
activation: relu
tanh_output: true
