#!/usr/bin/env python3
"""Train a spiking actor network (or the MLP baseline) with TD3 on the MJX reacher: ``python train.py --help``.

The command line lives in ``snntd3_jax.cli.train``.
"""

from snntd3_jax.cli.train import exit_process, main

if __name__ == "__main__":
    exit_process(main())
