#!/usr/bin/env python3
"""Evaluate a trained actor on fresh random targets or following an IMU: ``python evaluate.py --help``.

The command line lives in ``snntd3_jax.cli.evaluate``.
"""

import sys

from snntd3_jax.cli.evaluate import main

if __name__ == "__main__":
    sys.exit(main())
