"""MuJoCo: models from the same parameters, gear friction, energy books, replay, and the controllers."""
