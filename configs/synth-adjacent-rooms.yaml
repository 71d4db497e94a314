# Generator settings for `seg2reg synth --config`: every doorway and open-plan opening shows a
# room behind it (side walls, back wall, corners) instead of the generator-3 shell. Used for the
# synthetic test set of rooms behind openings (MODEL_CARD.md):
#   seg2reg synth --out synth_adjacent --n 100 --seed 5200000 --size 512x1024 --config configs/synth-adjacent-rooms.yaml
adjacent_room_probability: 1.0
