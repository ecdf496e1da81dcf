import sys

from wag.cli import main

sys.exit(main())
