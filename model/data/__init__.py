"""Datasets, the synthetic room generator and augmentations; all yield ``LayoutSample``."""
