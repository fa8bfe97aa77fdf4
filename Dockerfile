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
    QUADLINK_CONFIG=/config/quadlink.toml \
    NUMBA_CACHE_DIR=/var/cache/quadlink-numba
# Each service overrides this with its own role's check (docker-compose.yml).
HEALTHCHECK --interval=5s --timeout=3s --start-period=10s --retries=3 \
    CMD ["quadlink", "health", "--process"]
ENTRYPOINT ["quadlink"]
CMD ["--help"]
WORKDIR /out

# The runtime dependencies first, on their own layer, read from pyproject.toml: a change to the
# sources then rebuilds in seconds instead of reinstalling numpy, scipy, numba and the rest.
# setuptools comes here too, so that the project's own install below needs no network.
COPY pyproject.toml constraints.txt /app/
RUN cd /app && python -c "import tomllib; print(*tomllib.load(open('pyproject.toml', 'rb'))\
['project']['dependencies'], sep='\\n')" > /tmp/requirements.txt \
    && python -m pip install -c constraints.txt -r /tmp/requirements.txt "setuptools>=77" wheel \
    && rm /tmp/requirements.txt \
    && useradd --create-home --uid 1000 quadlink \
    && mkdir -p /config && chown quadlink /out /config

# Then the project (no dev extra here) and the example plug-in law (examples/pd-law: `--controller
# pd`), what .dockerignore lets in, in one step, since every step costs seconds on the classic
# builder. The compiled kernels (the plant's, sitl.kernel, and the
# hybrid laws', controller.kernel) are compiled here, once, into numba's cache: a simulator or
# controller container then starts in a fraction of a second instead of compiling for seconds.
COPY . /app/
RUN cd /app && python -m pip install --no-deps --no-build-isolation . examples/pd-law \
    && (cd / && python -c "from quadlink.sitl import kernel, period, truth; print('plant:', kernel.warm(), truth.warm(), period.warm())" \
        && python -c "from quadlink.controller import kernel; print('laws:', kernel.warm())") \
    && cp config/compose.toml /config/quadlink.toml \
    && chown -R quadlink /config "$NUMBA_CACHE_DIR"
USER quadlink
