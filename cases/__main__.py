"""``python -m cases``: ``qpmpc serve`` (the BOPTEST-compatible server, :mod:`qpmpc.cli.serve`).

An entry point, part of the command line: the ``cases`` library itself never imports qpmpc.
"""

from __future__ import annotations

import sys

from qpmpc.cli.serve import main

if __name__ == "__main__":
    sys.exit(main(prog="python -m cases"))
