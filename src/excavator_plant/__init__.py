"""Plant simulation of the excavator: wheeled base and arm models, and the plant node."""
