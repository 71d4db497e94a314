"""Training augmentation: LayoutWarp geometric transforms and photometric RandAugment."""
