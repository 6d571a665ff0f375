import sys

from scatterlib.cli import main

sys.exit(main())
