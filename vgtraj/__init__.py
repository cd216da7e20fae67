"""vgtraj: traffic trajectory proposals from a video GAN on bird's-eye-view occupancy videos."""

__version__ = "0.1.0"
