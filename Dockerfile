# The image of every Shoal service in compose.yaml: the `shoal` entry point and nothing else
# (the shipped scenarios and problem files included: `shoal run NAME` works in it).
FROM python:3.11-slim
WORKDIR /shoal
COPY pyproject.toml setup.py README.md LICENSE ./
COPY shoal shoal
COPY proto proto
COPY agents agents
COPY supervisor supervisor
COPY simworld simworld
COPY scenarios scenarios
COPY problems problems
RUN pip install --no-cache-dir . \
    && groupadd --system --gid 10001 shoal \
    && useradd --system --uid 10001 --gid 10001 --home-dir /nonexistent \
       --shell /usr/sbin/nologin shoal
USER shoal
ENTRYPOINT []
CMD ["shoal", "--help"]
