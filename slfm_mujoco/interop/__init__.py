"""Bridges to neighbouring ecosystems: python-control (``linear``) and Gymnasium (``gym_env``).

Each module needs its optional extra (``control``, ``gym``); nothing below this layer imports
it. It may use the plant, the controllers, the runs and the renderer; only ``reproduce`` and
``cli`` may import it.
"""
