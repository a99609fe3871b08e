"""egotrav: semantic traversability learnt from egocentric walking video with automatic labels."""

__version__ = "0.1.0"
