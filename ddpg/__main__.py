import sys

from ddpg.cli.main import main

sys.exit(main())
