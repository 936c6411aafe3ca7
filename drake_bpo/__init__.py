"""drake_bpo: robot base-pose optimization on Drake.

Nothing heavy is imported here: ``import drake_bpo`` stays cheap, the Drake-backed modules load on use.
"""

__version__ = "0.1.0"
