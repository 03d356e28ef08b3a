"""nlpplan: stiffness-aware posture planning for machining and polishing robots."""

__version__ = "0.1.0"
