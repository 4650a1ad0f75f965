"""`python -m mpbench.train ARGS` is `mpbench train ARGS`: the entry point for `torchrun`,
e.g. `torchrun --standalone --nproc_per_node=2 -m mpbench.train MODEL --out CKPT`."""

import sys

from mpbench.cli import main

sys.exit(main(["train", *sys.argv[1:]]))
