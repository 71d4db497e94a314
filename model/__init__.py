"""seg2reg training side (torch): backbones, the Seg2Reg head, rendering losses, data, export.

May import ``seg2reg.service`` geometry; the runtime never imports this package.
"""
