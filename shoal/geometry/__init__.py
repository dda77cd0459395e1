"""Pure geometry: paths (lines, circles, B-splines), ellipses and distances."""
