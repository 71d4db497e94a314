"""``python -m seg2reg.cli``: the console script, e.g. for ``torchrun -m seg2reg.cli train ...``."""

from seg2reg.cli.main import main

main()
