# Generator settings for `seg2reg synth --config`: every doorway and open-plan opening shows a
# room behind it, and half of the scenes give those rooms a floor of their own material, 30 % walls
# of their own. Used for the synthetic test set of rooms behind openings in other materials (MODEL_CARD.md):
#   seg2reg synth --out synth_adjacent_materials --n 100 --seed 5300000 --size 512x1024 --config configs/synth-adjacent-materials.yaml
adjacent_room_probability: 1.0
adjacent_floor_probability: 0.5
adjacent_wall_probability: 0.3
