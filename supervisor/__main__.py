"""`python -m supervisor ...` is `shoal supervisor ...`."""

import sys

from shoal.cli import main

sys.exit(main(["supervisor", *sys.argv[1:]]))
