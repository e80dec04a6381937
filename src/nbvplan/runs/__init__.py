"""Runs: one module per job the command line offers (plan, select, study, report).

Each run takes typed options (frozen dataclasses whose defaults are the command line's
defaults) and an output folder, reads its inputs through :mod:`nbvplan.io`, calls the core,
writes its outputs atomically, and returns what it computed and wrote. Runs never print and
never parse command-line text: :mod:`nbvplan.cli` parses, shows progress through the runs'
callbacks, and prints. Python code can call a run directly, as the tests do.
"""
