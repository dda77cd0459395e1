"""The vehicle process: observers -> controller -> command, one OS process per vehicle."""
