"""aerial-tapearm: aerial manipulation with a drone-mounted, high-extension pinched-tape arm."""

__version__ = "0.1.0"
