"""The co-simulation engine, knowing nothing of the paper's experiments: system packages
(``system``), the masters (``master``), result files (``export``), command files
(``command_file``), the errors users meet (``errors``), signals (``interrupts``), progress
and display conventions, and the checks of an FMU's binaries (``binaries``).
"""
