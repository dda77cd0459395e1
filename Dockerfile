# The image of every Shoal service in compose.yaml: the `shoal` entry point and nothing else.
FROM python:3.11-slim
WORKDIR /shoal
COPY pyproject.toml README.md ./
COPY shoal shoal
COPY proto proto
COPY agents agents
COPY supervisor supervisor
COPY simworld simworld
RUN pip install --no-cache-dir . \
    && useradd --system --uid 10001 --home-dir /nonexistent --shell /usr/sbin/nologin shoal
USER shoal
ENTRYPOINT []
CMD ["shoal", "--help"]
