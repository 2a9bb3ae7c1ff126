"""``python -m sandshape``: the command line, with a clean Ctrl-C even while it starts."""

import sys

try:
    from sandshape.cli import run
except KeyboardInterrupt:  # pressed while the imports ran
    sys.stderr.write("interrupted\n")
    sys.exit(130)

run()
