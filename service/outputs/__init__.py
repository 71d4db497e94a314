"""Files a person can use, made from a ``Layout``: NumPy/OpenCV in, bytes or text out.

One module per output, each torch-free and importable without its optional libraries
(the CLI writes the files, the REST service may serve the same bytes):

``overlay``
    the floor and ceiling boundaries and the visible wall corners drawn on the panorama (PNG).
``plan_svg``
    a top view in metres: wall lengths, area, height, camera, scale bar, the panorama's
    centre direction (SVG text).
``mesh``
    floor, ceiling and walls textured with the panorama (glTF 2.0 binary, ``.glb``); needs
    the ``mesh`` extra (``pip install "seg2reg[mesh]"``).
``horizonnet``
    HorizonNet's inference JSON (``{"z0", "z1", "uv"}``) and its ``label_cor`` corner text.

Every writer takes the ``seg2reg.service.layout.Layout`` in metres (camera at the origin,
paper frame of ``seg2reg.service.geometry.equirect``) and, where it needs one, the input
panorama as (H, W, 3) uint8 RGB at its own resolution.
"""
