"""What every fleet process runs on: its Node (arguments, bus, counters, main loop), the Zenoh
session factory, and attaching a tool to a running fleet from RUN_DIR."""
