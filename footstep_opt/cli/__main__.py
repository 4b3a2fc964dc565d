"""``python -m footstep_opt.cli``: the ``footstep-opt`` command."""

import sys

from footstep_opt.cli import main

sys.exit(main())
