"""``python -m surrogates``: the evaluation command line (:func:`surrogates.evaluate.main`).

Commands::

    python -m surrogates table DATASET.npz MODEL.pt [MODEL.pt ...] [--units minmax] [--per-output]
    python -m surrogates lag-study DATASET.npz --kind mlp --lags 1,1,1 1,5,5 --epochs 50
    python -m surrogates ensemble OUT.pt MEMBER.pt MEMBER.pt [MEMBER.pt ...]
"""

from __future__ import annotations

import sys

from surrogates.evaluate import main

if __name__ == "__main__":
    sys.exit(main())
