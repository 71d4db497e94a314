"""Pure NumPy geometry: conventions (``equirect``), ray marching and polygon merging."""
