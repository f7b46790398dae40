"""``python -m apf_mav``: the ``apf-mav`` command."""

import sys

from apf_mav.cli.main import main

sys.exit(main())
