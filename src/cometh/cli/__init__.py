"""The ``cometh`` command line (one module per command family)."""
