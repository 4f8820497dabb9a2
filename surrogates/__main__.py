"""``python -m surrogates``: the ``qpmpc surrogates`` commands (:mod:`qpmpc.cli.surrogates`).

Commands::

    python -m surrogates table DATASET.npz MODEL.pt [MODEL.pt ...] [--units minmax] [--per-output]
    python -m surrogates lag-study DATASET.npz --kind mlp --lags 1,1,1 1,5,5 --epochs 50
    python -m surrogates ensemble OUT.pt MEMBER.pt MEMBER.pt [MEMBER.pt ...]

An entry point, part of the command line: the ``surrogates`` library itself never imports the CLI.
"""

from __future__ import annotations

import sys

from qpmpc.cli.surrogates import main

if __name__ == "__main__":
    sys.exit(main())
