"""Synthetic room panoramas with exact layouts: the default model's training data.

``generate_sample(seed)`` renders one room (NumPy/OpenCV only); ``SyntheticRoomDataset``
(torch, import it from ``seg2reg.model.data.synth.dataset``) serves them on the fly;
``write_sample`` / ``load_synthetic_dir`` store them; ``seg2reg synth`` writes a folder.
"""

from seg2reg.model.data.synth.config import GENERATOR_VERSION, SynthConfig
from seg2reg.model.data.synth.generator import generate_sample
from seg2reg.model.data.synth.storage import load_sample, load_synthetic_dir, rerender, write_sample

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


def __getattr__(name: str) -> object:
    """Import ``SyntheticRoomDataset`` (and so torch) only when it is asked for."""
    if name == "SyntheticRoomDataset":
        from seg2reg.model.data.synth.dataset import SyntheticRoomDataset

        return SyntheticRoomDataset
    raise AttributeError(name)
