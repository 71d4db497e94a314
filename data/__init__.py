"""Layout data (torch-free): the ``LayoutSample`` type, dataset loaders (ZInD, HorizonNet folders,
MatterportLayout JSON), the synthetic room generator, augmentations, and the one dataset
registry (``registry``) that training and evaluation both read."""
