"""The shipped scenario files (installed as ``trident_cli.scenarios``; read with importlib.resources)."""
