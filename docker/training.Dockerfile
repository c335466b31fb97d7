# Training host image: policy training and inference (torch), skill learning.
FROM python:3.11-slim
ENV PYTHONUNBUFFERED=1
WORKDIR /opt/mimic
COPY pyproject.toml README.md ./
COPY requirements/ requirements/
COPY shared/ shared/
COPY services/ services/
COPY models/ models/
RUN pip install --no-cache-dir -c requirements/lock.txt ".[training]"
USER nobody
