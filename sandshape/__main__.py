"""``python -m sandshape``: the command line, with a clean Ctrl-C or SIGTERM while it starts."""

import signal
import sys


def _terminated(signum, frame):
    sys.stderr.write("terminated\n")
    sys.exit(143)


# Until a command installs its own handler (sandshape.commands.user_errors), SIGTERM during the
# imports ends the process with the same code and one line, like Ctrl-C.
signal.signal(signal.SIGTERM, _terminated)
try:
    from sandshape.cli import run
except KeyboardInterrupt:  # pressed while the imports ran
    sys.stderr.write("interrupted\n")
    sys.exit(130)

run()
