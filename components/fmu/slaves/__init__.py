"""Thin pythonfmu wrappers over the cores: one concrete Fmi2Slave per module.

Each FMU class has the name of its FMU (modelIdentifier) and wraps the core
of the same role, imported by module (``from components import plant``) so
that the two never shadow each other.
"""
