"""``python -m flexspine`` runs the command line (``flexspine reproduce ...``)."""

import sys

from .cli import main

sys.exit(main())
