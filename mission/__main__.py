import sys

from mission.main import main

sys.exit(main())
