"""Synthetic room panoramas with exact layouts: the default model's training data.

``generate_sample(seed)`` renders one room (NumPy/OpenCV only); ``SyntheticRoomDataset``
serves them on the fly;
``write_sample`` / ``load_synthetic_dir`` store them; ``seg2reg synth`` writes a folder.
"""

from seg2reg.data.synth.config import GENERATOR_VERSION, SynthConfig
from seg2reg.data.synth.dataset import SyntheticRoomDataset
from seg2reg.data.synth.generator import generate_sample
from seg2reg.data.synth.storage import load_sample, load_synthetic_dir, rerender, write_sample

__all__ = [
    "GENERATOR_VERSION",
    "SynthConfig",
    "generate_sample",
    "load_sample",
    "load_synthetic_dir",
    "rerender",
    "write_sample",
    "SyntheticRoomDataset",
]
