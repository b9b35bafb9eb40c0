# The tdacm image: every service of every stack runs from it (deploy/*.yaml, docker-compose.yml).
#   docker build -f deploy/Dockerfile -t tdacm:local .
# Torch: pass a CPU wheel index to avoid the multi-GB CUDA build, e.g.
#   docker build --build-arg PIP_EXTRA_INDEX_URL=<your PyTorch CPU wheel index> ...
FROM python:3.11-slim
ARG PIP_EXTRA_INDEX_URL=""
ENV PIP_EXTRA_INDEX_URL=${PIP_EXTRA_INDEX_URL} PYTHONUNBUFFERED=1 RERUN_ANALYTICS=0
RUN apt-get update && apt-get install -y --no-install-recommends libgl1 libglib2.0-0 \
    && rm -rf /var/lib/apt/lists/*
WORKDIR /opt/tdacm
COPY pyproject.toml README.md ./
COPY schemas schemas
COPY tdacm tdacm
COPY services services
COPY deploy deploy
RUN pip install --no-cache-dir .
# Stacks use host networking: the Zenoh endpoints stay on loopback or name their peers.
CMD ["tdacm", "up", "deploy/sim.yaml"]
