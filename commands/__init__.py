"""The `physics-bridge` command and the subcommands that span several areas (check, demo).

This is the top layer: it may import every other package; nothing imports it.
"""
