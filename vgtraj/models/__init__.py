"""The video GAN networks: LongVideoGAN-style generator and discriminator, and D-input augmentation."""

from vgtraj.models.augment import AugmentConfig, augment_video
from vgtraj.models.discriminator import Discriminator
from vgtraj.models.generator import Generator, spatial_plan, videos_to_uint8
from vgtraj.models.layers import count_params

__all__ = ["AugmentConfig", "Discriminator", "Generator", "augment_video", "count_params", "spatial_plan",
           "videos_to_uint8"]
