"""The predictor runtime: image decoding, the onnxruntime session and ``LayoutPredictor``.

It imports only ``core``; the REST layer, batch jobs, evaluation and training use it.
"""
