"""The world process: true state of every vehicle, target and obstacle, and the clock."""
