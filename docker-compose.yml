# quadlink under docker compose: the eclipse/zenoh router, the simulator, the bridge, the
# controller, and monitors under the "monitor" profile. Every quadlink service runs the same
# image (Dockerfile) with its own command; configuration is config/compose.toml, mounted, and
# QUADLINK_CONFIG. QGroundControl on a Linux host sees the vehicle on UDP 14550 without setup
# (the bridge sends to host.docker.internal, which extra_hosts maps to the host gateway); for
# macOS and Windows see the README.
#
#   docker compose up                     # zenoh, sitl, bridge, controller
#   docker compose --profile monitor up   # and the Foxglove live view on ws://localhost:8765
#
# Published ports (7447, 5760, 8765) listen on 127.0.0.1 only; QUADLINK_PUBLISH=0.0.0.0 opens
# them to the network (then see README, Reliability and security). The HIL link (4560, network
# hil) is never published.

x-quadlink: &quadlink
  build:
    context: .
    args:
      BASE: ${QUADLINK_BASE:-python:3.11-slim}  # scripts/docker-images makes one without a registry
  image: quadlink:0.1.0
  environment:
    QUADLINK_CONFIG: /config/quadlink.toml
  volumes:
    - ./config/compose.toml:/config/quadlink.toml:ro
  restart: unless-stopped

services:
  zenoh:
    # The router of the eclipse-zenoh version in constraints.txt, with its defaults (zenohd
    # listens on tcp/7447; multicast does not cross Docker's bridge network anyway).
    # ZENOH_IMAGE: the same router built here from crates.io (scripts/docker-images).
    image: ${ZENOH_IMAGE:-eclipse/zenoh:1.10.2}
    # Its access rules (docker/zenohd.json5): telemetry for anyone, quadlink/*/cmd/** for
    # nobody (README, Reliability and security).
    command: ["-c", "/zenohd.json5"]
    volumes:
      - ./docker/zenohd.json5:/zenohd.json5:ro
    ports:
      - "${QUADLINK_PUBLISH:-127.0.0.1}:7447:7447"
    restart: unless-stopped

  sitl:
    <<: *quadlink
    command: ["sitl", "--realtime"]
    networks: [hil]  # the HIL link alone: ground stations and Zenoh never reach the simulator
    healthcheck:
      test: ["CMD", "quadlink", "health", "--tcp-listen", "4560"]
      interval: 5s
      timeout: 3s
      retries: 5

  bridge:
    <<: *quadlink
    command: ["bridge"]
    depends_on:
      - zenoh
    extra_hosts:
      - "host.docker.internal:host-gateway"
    ports:
      - "${QUADLINK_PUBLISH:-127.0.0.1}:5760:5760"  # ground stations that connect over TCP
    healthcheck:
      test: ["CMD", "quadlink", "health", "--udp-bound", "14590"]
      interval: 5s
      timeout: 3s
      retries: 5

  controller:
    <<: *quadlink
    # QUADLINK_CONTROLLER: the law flown, a built-in (hybrid-bl, hybrid, pid) or a plug-in the
    # image has (pd, examples/pd-law); README "Bring your own controller" adds yours.
    command: ["controller", "--vehicle", "--host", "sitl", "--gcs", "bridge:14590",
              "--controller", "${QUADLINK_CONTROLLER:-hybrid-bl}"]
    networks: [default, hil]
    depends_on:
      sitl:
        condition: service_healthy
      bridge:
        condition: service_healthy
    healthcheck:
      test: ["CMD", "quadlink", "health", "--tcp-connected", "4560"]
      interval: 5s
      timeout: 3s
      retries: 5

  foxglove:
    <<: *quadlink
    profiles: ["monitor"]
    command: ["foxglove", "--host", "0.0.0.0", "--port", "8765"]
    depends_on:
      - zenoh
    ports:
      - "${QUADLINK_PUBLISH:-127.0.0.1}:8765:8765"
    healthcheck:  # until it listens, Docker's proxy accepts a client on 8765 and drops it
      test: ["CMD", "quadlink", "health", "--tcp-listen", "8765"]
      interval: 5s
      timeout: 3s
      retries: 5

  monitor:
    <<: *quadlink
    profiles: ["monitor"]
    command: ["monitor"]
    depends_on:
      - zenoh
    tty: true
    restart: "no"

networks:
  default: {}
  # The simulator and the controller: cut it (docker network disconnect quadlink_hil ...) and
  # the vehicle still tells ground stations that its simulator is gone.
  hil: {}
