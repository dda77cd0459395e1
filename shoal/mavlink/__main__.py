"""`python -m shoal.mavlink ...` is `shoal bridge mavlink ...`."""

import sys

from shoal.cli import main

sys.exit(main(["bridge", "mavlink", *sys.argv[1:]]))
