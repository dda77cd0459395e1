"""The recorder process (RUN_DIR/run.mcap) and `shoal recover` of its segments.
`python -m shoal.recorder` is `shoal recorder`."""
