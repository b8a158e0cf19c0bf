"""`python -m amph_ros2cli` is `ros2`."""

import sys

from amph_ros2cli.cli import main

sys.exit(main())
