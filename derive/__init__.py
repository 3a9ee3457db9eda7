"""Symbolic derivation and code generation for sensorless impedance control.

Data flow: arm file (armfile) -> symbolic model (kinematics, dynamics,
taskspace) -> expression set (expressions) -> straight-line program (program)
-> backends (backends.python, backends.c) -> generated files (generate).
"""
GENERATOR_NAME = "tachi-impedance derive"
GENERATOR_VERSION = "0.1.0"
