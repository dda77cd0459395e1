"""Foxglove: the channels of the recording and of the live bridge, the layout file, and the
live WebSocket bridge process. `python -m shoal.foxglove` is `shoal bridge foxglove`."""
