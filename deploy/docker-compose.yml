# The V2V swarm on two networks, as in a car:
#   v2v      the V2V router and the vehicles: scans, occupied areas, neighbour queries,
#            FDII reports, liveliness (the radio link between cars; faults hit only this one)
#   sensors  the sensor-bus router, the simulator harness and the vehicles: the simulated
#            on-board LiDAR, state and map (sim/v1/**), the commands, a copy of the reports
#   docker build -f deploy/Dockerfile -t v2v-defence:latest .
#   V2V_SCENARIO=scenarios/paper/neo.yaml V2V_VEHICLES=A,B,C \
#     docker compose -f deploy/docker-compose.yml up --scale vehicle=3
# The same file is played without Docker, each service in its own network namespace with one
# interface per network it joins, by
#   v2v swarm deploy/docker-compose.yml [--faults all] [--secure]
# Endpoints are explicit (V2V_CONNECT, V2V_SIM_CONNECT): multicast scouting does not cross
# docker networks.
name: v2v

x-common-env: &common-env
  V2V_SCENARIO: ${V2V_SCENARIO:-scenarios/paper/neo.yaml}
  V2V_VEHICLES: ${V2V_VEHICLES:-}
  PYTHONUNBUFFERED: "1"

# The V2V link's TCP: retransmission timeout floor 20 ms instead of Linux's 200 ms (RTT on
# the link is ~1 ms). With 200 ms, two losses of one segment stall the stream 600 ms, past
# zenoh's 500 ms lease, and the session is torn down and rebuilt under loss (issue 7,
# loss-30pct). Per network namespace; needs Linux >= 6.11 (older kernels: the route
# attribute, `ip route change <v2v subnet> dev eth0 rto_min 20ms`, in the container).
x-v2v-sysctls: &v2v-sysctls
  net.ipv4.tcp_rto_min_us: "20000"

x-zenohd-health: &zenohd-health
  test: ["CMD", "wget", "-q", "-O", "/dev/null", "http://127.0.0.1:8000/@/local/router"]
  interval: 2s
  timeout: 2s
  retries: 15
  start_period: 2s

services:
  router:                            # the V2V router
    image: eclipse/zenoh:1.10.2      # = the eclipse-zenoh Python package's version
    hostname: router
    entrypoint: ["/zenohd"]
    command: ["-c", "/etc/zenoh/router.json5"]
    volumes:
      - ./zenoh:/etc/zenoh:ro
    environment:
      RUST_LOG: warn
    ports:
      - "7447:7447"
    healthcheck: *zenohd-health
    restart: unless-stopped
    sysctls: *v2v-sysctls
    networks: [v2v]

  sensor-router:                     # the sensor bus (on board in a real car)
    image: eclipse/zenoh:1.10.2
    hostname: sensor-router
    entrypoint: ["/zenohd"]
    command: ["-c", "/etc/zenoh/sensor-router.json5"]
    volumes:
      - ./zenoh:/etc/zenoh:ro
    environment:
      RUST_LOG: warn
    ports:
      - "7448:7447"
    healthcheck: *zenohd-health
    restart: unless-stopped
    networks: [sensors]

  # a second V2V router bridged to the first: `docker compose --profile bridge up`
  router-b:
    image: eclipse/zenoh:1.10.2
    hostname: router-b
    profiles: [bridge]
    entrypoint: ["/zenohd"]
    command: ["-c", "/etc/zenoh/router-b.json5"]
    volumes:
      - ./zenoh:/etc/zenoh:ro
    environment:
      RUST_LOG: warn
    depends_on:
      router: { condition: service_healthy }
    healthcheck: *zenohd-health
    restart: unless-stopped
    sysctls: *v2v-sysctls
    networks: [v2v]

  harness:
    image: v2v-defence:latest
    build: { context: .., dockerfile: deploy/Dockerfile }
    hostname: harness
    command: ["harness", "${V2V_SCENARIO:-scenarios/paper/neo.yaml}", "--connect", "tcp/sensor-router:7447",
              "--mode", "realtime", "--record", "/data/run.jsonl"]
    environment:
      <<: *common-env
      V2V_CONNECT: tcp/sensor-router:7447   # its only bus (the image's health check reads it)
    volumes:
      - ../out/swarm:/data
    depends_on:
      sensor-router: { condition: service_healthy }
    restart: "no"                    # one scene, then exit; the record stays in out/swarm/
    networks: [sensors]

  vehicle:                           # docker compose up --scale vehicle=N
    image: v2v-defence:latest
    command: ["vehicle"]             # endpoints from the environment below
    environment:                     # id: V2V_VEHICLE_ID, else replica N -> N-th of V2V_VEHICLES
      <<: *common-env
      V2V_CONNECT: tcp/router:7447
      V2V_SIM_CONNECT: tcp/sensor-router:7447
    depends_on:
      router: { condition: service_healthy }
      sensor-router: { condition: service_healthy }
    restart: on-failure
    stop_grace_period: 3s
    sysctls: *v2v-sysctls
    networks: [v2v, sensors]         # eth0: V2V link, eth1: sensor bus

networks:
  v2v:
    driver: bridge
  sensors:
    driver: bridge
