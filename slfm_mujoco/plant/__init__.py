"""The plant: Table 1 parameters, coordinates, MJCF builder, MuJoCo, beam, reduced models.

Imports the fractional core only; nothing of control, sim, outputs or cli.
"""
