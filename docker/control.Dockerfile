# Control host image: capture replay, mapping, balance, planning, simulation, evaluation. No torch.
FROM python:3.11-slim
RUN apt-get update \
 && apt-get install -y --no-install-recommends libosmesa6 \
 && rm -rf /var/lib/apt/lists/*
# The trajectory planner's numba kernels are compiled at build time into NUMBA_CACHE_DIR, which the
# service user owns: a host with another CPU recompiles them once there at start (warm_up, before ready).
ENV MUJOCO_GL=osmesa PYTHONUNBUFFERED=1 NUMBA_CACHE_DIR=/opt/mimic/.numba-cache
WORKDIR /opt/mimic
COPY pyproject.toml README.md ./
COPY requirements/ requirements/
COPY shared/ shared/
COPY services/ services/
COPY models/ models/
RUN pip install --no-cache-dir -c requirements/lock.txt . \
 && python -c "import importlib.util, sys; sys.exit(importlib.util.find_spec('torch') is not None)" \
 && python -c "from services.trajectory_planning.planner import TrajectoryPlanner; TrajectoryPlanner().warm_up()" \
 && chown -R nobody "$NUMBA_CACHE_DIR"
USER nobody
