"""CLI command modules.

Each module here defines ``register(app)`` and adds its commands to the
``twin`` Typer app; ``twin.cli`` discovers them at start-up. Keep heavy
imports inside the command functions so ``twin --help`` stays fast.
"""
