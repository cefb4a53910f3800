# One image for every service of compose.yaml; the service is chosen by the command (router, source, mapper, ...).
FROM python:3.11-slim
WORKDIR /app
COPY pyproject.toml README.md ./
COPY shared ./shared
COPY services ./services
COPY hands ./hands
COPY compose.yaml ./
RUN pip install --no-cache-dir -e .
# The per-frame kernels compiled into the image (Numba's cache beside the sources), not in every container's start.
RUN python -c "from shared.algorithms.mapping import compiled; compiled.prepare()"
ENV HANDMAP_CACHE_DIR=/cache
ENTRYPOINT ["handmap"]
CMD ["--help"]
