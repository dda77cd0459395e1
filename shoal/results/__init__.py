"""After a run: summary.json, the recording read back as arrays, metrics (path following,
deadlocks), figures and the HTML report."""
