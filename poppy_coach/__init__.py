"""poppy-coach: a Poppy humanoid robot that coaches low-back-pain rehabilitation exercises."""

__version__ = "0.1.0"
