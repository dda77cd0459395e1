# The image of every Shoal service in compose.yaml: the `shoal` entry point and nothing else.
FROM python:3.11-slim
WORKDIR /shoal
COPY pyproject.toml README.md ./
COPY shoal shoal
COPY proto proto
COPY agents agents
COPY supervisor supervisor
COPY simworld simworld
RUN pip install --no-cache-dir .
ENTRYPOINT []
CMD ["shoal", "--help"]
