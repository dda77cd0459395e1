"""`python -m shoal.recorder ...` is `shoal recorder ...`."""

import sys

from shoal.cli import main

sys.exit(main(["recorder", *sys.argv[1:]]))
