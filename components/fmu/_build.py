"""What a build of an FMU baked into its copy of this package; this is the checkout's.

``components.fmu.build`` writes this module anew into each FMU it builds: the model it is,
the build's hash (part of the package's name, which is how the FMU's code can never be
confused with another build's or a host's), and start values that differ from the
parameter table (e.g. those of a cross-check export).
"""

MODEL = None
"""The FMU (model identifier) this copy was built into; None in the checkout."""

BUILD = "checkout"
"""The build hash; "checkout" for the sources themselves."""

GUID = None
"""The FMU's GUID, as its modelDescription.xml gives it; None in the checkout."""

START_VALUES = {}
"""{parameter name: SI value}: start values that differ from components.cores.parameters."""
