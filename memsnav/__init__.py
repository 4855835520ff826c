"""The memsnav command line: the face of the rooms, and nothing else."""

__version__ = "0.1.0"
