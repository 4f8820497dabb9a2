"""``python -m cases.server``: ``qpmpc serve`` (:mod:`qpmpc.cli.serve`), an entry point of the command line."""

import sys

from qpmpc.cli.serve import main

if __name__ == "__main__":
    sys.exit(main(prog="python -m cases.server"))
