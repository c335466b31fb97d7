# Training host image: policy training and inference (torch).
FROM python:3.11-slim
ENV PYTHONUNBUFFERED=1
WORKDIR /opt/mimic
COPY pyproject.toml README.md ./
COPY requirements/ requirements/
COPY shared/ shared/
COPY services/ services/
COPY models/ models/
# torch's CPU build from PyTorch's own index first: PyPI's torch==2.13.0 for Linux is the CUDA build,
# several GB of nvidia-* wheels. The lock's torch==2.13.0 then accepts the installed 2.13.0+cpu.
# For a GPU training host: --build-arg TORCH_INDEX=https://download.pytorch.org/whl/cu128 (or another).
ARG TORCH_INDEX=https://download.pytorch.org/whl/cpu
RUN pip install --no-cache-dir -c requirements/lock.txt --index-url "$TORCH_INDEX" torch==2.13.0
RUN pip install --no-cache-dir -c requirements/lock.txt ".[training]"
USER nobody
