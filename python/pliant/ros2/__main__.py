"""``python -m pliant.ros2``: the bridge process (``pliant ros2`` starts it)."""

import sys

from .bridge import main

sys.exit(main())
