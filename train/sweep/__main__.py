"""``python -m train.sweep ...``: the same as ``python -m train sweep ...``."""

import sys

from train.sweep.tune import main

sys.exit(main())
