# zenohd, built from crates.io by scripts/docker-images (the build context holds the binary), on
# the project's Debian base: the router the compose test runs where eclipse/zenoh cannot be
# pulled. Started as the official image starts it (eclipse-zenoh/zenoh's Dockerfile): an
# entrypoint that echoes and execs `/zenohd $*`, RUST_LOG=info, ports 7447 (tcp, udp) and 8000.
# Unlike the official image it carries no plugin libraries (cargo install builds zenohd alone);
# quadlink uses none.
ARG BASE=quadlink-base:bookworm
FROM ${BASE}
COPY zenohd /zenohd
RUN printf '#!/bin/sh\necho " * Starting: /zenohd $*"\nexec /zenohd $*\n' > /entrypoint.sh \
    && chmod +x /entrypoint.sh /zenohd
EXPOSE 7447/udp 7447/tcp 8000/tcp
ENV RUST_LOG=info
ENTRYPOINT ["/entrypoint.sh"]
