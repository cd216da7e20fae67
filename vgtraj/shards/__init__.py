"""WebDataset shards of clips: the one on-disk format shared by real and generated clips.

A sample holds ``frames.<codec>`` (uint8 RGB [T,H,W,3], lossless), ``meta.json`` and, for real
clips only, ``truth.npz`` (columns; see ``vgtraj.shards.clip``).
"""

from vgtraj.shards.clip import Clip
from vgtraj.shards.reader import decode_sample, expand_shards, iter_clips, iter_samples
from vgtraj.shards.writer import write_shard

__all__ = ["Clip", "decode_sample", "expand_shards", "iter_clips", "iter_samples", "write_shard"]
