"""Qt views of the project model: each gets the model, subscribes to it, writes through setters."""
