"""``python -m nbvplan.cli``: the same as the ``nbvplan`` console script."""

from nbvplan.cli import main

main()
