# Control host image: capture replay, mapping, balance, planning, simulation, evaluation. No torch.
FROM python:3.11-slim
RUN apt-get update \
 && apt-get install -y --no-install-recommends libosmesa6 \
 && rm -rf /var/lib/apt/lists/*
ENV MUJOCO_GL=osmesa PYTHONUNBUFFERED=1
WORKDIR /opt/mimic
COPY pyproject.toml README.md ./
COPY requirements/ requirements/
COPY shared/ shared/
COPY services/ services/
COPY models/ models/
RUN pip install --no-cache-dir -c requirements/lock.txt . \
 && python -c "import importlib.util, sys; sys.exit(importlib.util.find_spec('torch') is not None)"
USER nobody
