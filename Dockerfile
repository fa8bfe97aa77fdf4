# One image for every role of the stack (docker-compose.yml picks the command): sitl, bridge,
# controller, monitor, foxglove, record, mission. Non-root; dependencies pinned by
# constraints.txt, the same file scripts/_venv.sh installs the tests with.
#
# BASE: any image with CPython 3.11 whose `python` has pip. Users get python:3.11-slim; where no
# registry can be reached, scripts/docker-images makes quadlink-base:bookworm from Debian's
# packages (docker-compose.yml passes QUADLINK_BASE through).
ARG BASE=python:3.11-slim
FROM ${BASE}

ENV PYTHONDONTWRITEBYTECODE=1 \
    PYTHONUNBUFFERED=1 \
    PIP_NO_CACHE_DIR=1 \
    PIP_DISABLE_PIP_VERSION_CHECK=1 \
    QUADLINK_CONFIG=/config/quadlink.toml

WORKDIR /app
COPY pyproject.toml README.md constraints.txt ./
COPY quadlink ./quadlink
COPY sitl ./sitl
COPY controller ./controller
COPY bridge ./bridge
COPY missions ./missions
COPY config ./config
# The project and its runtime dependencies at the versions the tests ran (no dev extra here).
# The plant's compiled kernel (sitl.kernel) is compiled here, once, into numba's cache: a
# simulator container then starts in a fraction of a second instead of compiling for four.
ENV NUMBA_CACHE_DIR=/var/cache/quadlink-numba
RUN python -m pip install -c constraints.txt . \
    && (cd / && python -c "from quadlink.sitl import kernel; print('plant:', kernel.warm())") \
    && useradd --create-home --uid 1000 quadlink \
    && mkdir -p /config /out \
    && cp config/compose.toml /config/quadlink.toml \
    && chown -R quadlink /out /config "$NUMBA_CACHE_DIR"
USER quadlink
WORKDIR /out

# Each service overrides this with its own role's check (docker-compose.yml).
HEALTHCHECK --interval=5s --timeout=3s --start-period=10s --retries=3 \
    CMD ["quadlink", "health", "--process"]
ENTRYPOINT ["quadlink"]
CMD ["--help"]
