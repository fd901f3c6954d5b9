"""The motion library: the robot model, motions, the validator, the store and the zenoh service."""
