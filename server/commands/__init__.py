"""The daemon's own ``teachd`` subcommands: ``serve`` (serve.py); ``migrate``, ``keys``, ``replay`` (admin.py)."""
