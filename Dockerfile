# One image for every service of compose.yaml; the service is chosen by the command (router, source, mapper, ...).
FROM python:3.11-slim
WORKDIR /app
COPY pyproject.toml README.md ./
COPY shared ./shared
COPY services ./services
COPY hands ./hands
COPY compose.yaml ./
RUN pip install --no-cache-dir -e .
ENV HANDMAP_CACHE_DIR=/cache
ENTRYPOINT ["handmap"]
CMD ["--help"]
