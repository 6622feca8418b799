"""The FMU packaging of the cores: the pythonfmu slave classes (``slaves``), the FMUs' own FMI
binary (``native/fmu_binary.c``) and the build that packs them (``build``).
"""
