"""`python -m shoal.router ...` is `shoal router ...`."""

import sys

from shoal.cli import main

sys.exit(main(["router", *sys.argv[1:]]))
