"""The command line (``apf-mav``): one module per verb, the live flight view, the plots.

The top floor: it may import anything below; nothing imports it. The ``fly --mock``
launcher here is the one place ``apf_mav`` uses ``sitl_mock``.
"""

from apf_mav.cli.main import build_parser, main

__all__ = ["build_parser", "main"]
