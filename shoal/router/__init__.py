"""The Zenoh router process of the router topology (`shoal run --router`, compose).
`python -m shoal.router` is `shoal router`."""
