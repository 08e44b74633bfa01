"""pwtf: Prompting with the Future — VLM-driven MPC in interactive digital twins."""

__version__ = "0.1.0"
