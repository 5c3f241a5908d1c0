mode: disturbed_action
