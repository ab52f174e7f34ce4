"""codriver: a TorchRL research framework for human-AI collaborative driving."""

__version__ = "0.1.0"
