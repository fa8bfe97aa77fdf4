"""`python -m quadlink ROLE ...`: the same command as `quadlink ROLE ...` (how quadlink up starts
its processes, so that they show in ps as `quadlink sitl`, `quadlink controller`, ...)."""

import sys

from quadlink.cli import main

sys.exit(main())
