"""The fractional core: Caputo kernels, the time stepper, exact Mittag-Leffler solutions.

Imports nothing of MuJoCo, of the plant or of anything above it.
"""
