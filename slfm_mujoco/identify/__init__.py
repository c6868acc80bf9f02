"""Calibration to a rig: recordings, the fit (``mujoco.sysid``) and the closed-loop replay.

The figures of a fit are drawn in :mod:`slfm_mujoco.outputs.identify`.
"""
