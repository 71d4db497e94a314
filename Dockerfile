# seg2reg REST service: POST /layout, the web page at /, GET /healthz and /readyz on port 8000.
#
#   docker build -t seg2reg .
#   docker run -p 8000:8000 seg2reg                                       # the bundled model
#   docker run -p 8000:8000 -v "$PWD/m.onnx:/models/m.onnx:ro" -e SEG2REG_MODEL_PATH=/models/m.onnx seg2reg
#
# The runtime is torch-free, so the image installs the base package and the `mesh` extra (GLB
# answers) only, without the train/test extras. With an unusable model the
# service starts, answers 503 and Docker reports it unhealthy.
#
# BASE is any Debian-like image with python3 (3.10+) and its venv module; .ci/docker builds one
# with debootstrap where no container registry is reachable.
ARG BASE=python:3.11-slim
FROM ${BASE}

ENV PYTHONDONTWRITEBYTECODE=1 \
    PYTHONUNBUFFERED=1 \
    PIP_NO_CACHE_DIR=1 \
    PIP_DISABLE_PIP_VERSION_CHECK=1 \
    VIRTUAL_ENV=/opt/seg2reg \
    PATH=/opt/seg2reg/bin:$PATH

WORKDIR /src
COPY pyproject.toml README.md constraints.txt ./
COPY service ./service
COPY data ./data
COPY evaluation ./evaluation
COPY model ./model
COPY cli ./cli
# constraints.txt pins every runtime dependency (.ci/freeze_constraints.py): no untested release.
RUN python3 -m venv /opt/seg2reg && python -m pip install -c constraints.txt ".[mesh]" && rm -rf /src

RUN useradd --create-home --uid 10001 seg2reg
USER seg2reg
WORKDIR /home/seg2reg

EXPOSE 8000

HEALTHCHECK --interval=30s --timeout=5s --start-period=30s --retries=3 \
    CMD ["python", "-c", "import urllib.request; urllib.request.urlopen('http://127.0.0.1:8000/readyz', timeout=4)"]

CMD ["seg2reg", "serve", "--host", "0.0.0.0", "--port", "8000"]
