"""`python -m shoal.foxglove ...` is `shoal bridge foxglove ...`."""

import sys

from shoal.cli import main

sys.exit(main(["bridge", "foxglove", *sys.argv[1:]]))
