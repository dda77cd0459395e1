"""`python -m simworld ...` is `shoal world ...`."""

import sys

from shoal.cli import main

sys.exit(main(["world", *sys.argv[1:]]))
