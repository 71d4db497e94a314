"""The core every other layer sits on: the layout engine and its geometry, options, errors.

No web framework and no onnxruntime here: ``runtime``, ``outputs``, ``batch`` and ``rest`` import
this package, and it imports none of them (``tests/test_architecture.py``).
"""
