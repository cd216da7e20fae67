"""Video GAN training (Lightning), data from shards, EMA, callbacks and generation.

Heavy modules import torch/lightning; import them directly (``vgtraj.training.module`` etc.).
"""
