"""``python -m ppcdm_ctrl.cli``: the ``ppcdm`` command."""

import sys

from ppcdm_ctrl.cli.main import main

sys.exit(main())
