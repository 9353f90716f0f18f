"""Steering controllers that drive the ChiralSwimmer FMU through fmpy.

This package never imports :mod:`swimmer_fmu`: it talks to the FMU as any
co-simulation host would.
"""
