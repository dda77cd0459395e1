"""Pure analysis of recorded series (no I/O)."""
