"""Scenarios: the reader, the registry of tables, ``[simulation]``, the TOML writer, the built-ins.

Imports plant and control only; nothing of sim, studies, identify, outputs or cli.
"""
