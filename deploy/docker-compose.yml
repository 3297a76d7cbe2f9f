# The V2V swarm: a Zenoh router, the simulator harness and N vehicles on one network.
#   docker build -f deploy/Dockerfile -t v2v-defence:latest .
#   V2V_SCENARIO=scenarios/paper/neo.yaml V2V_VEHICLES=A,B,C \
#     docker compose -f deploy/docker-compose.yml up --scale vehicle=3
# The same file is played without Docker, each service in its own network namespace, by
#   v2v swarm deploy/docker-compose.yml --vehicles 3 [--faults all]
# Endpoints are explicit (V2V_CONNECT): multicast scouting does not cross docker networks.
name: v2v

x-service-env: &service-env
  V2V_CONNECT: tcp/router:7447
  V2V_SCENARIO: ${V2V_SCENARIO:-scenarios/paper/neo.yaml}
  V2V_VEHICLES: ${V2V_VEHICLES:-}
  PYTHONUNBUFFERED: "1"

services:
  router:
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
    healthcheck:
      test: ["CMD", "wget", "-q", "-O", "/dev/null", "http://127.0.0.1:8000/@/local/router"]
      interval: 2s
      timeout: 2s
      retries: 15
      start_period: 2s
    restart: unless-stopped
    networks: [v2v]

  # a second router bridged to the first: `docker compose --profile bridge up`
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
    healthcheck:
      test: ["CMD", "wget", "-q", "-O", "/dev/null", "http://127.0.0.1:8000/@/local/router"]
      interval: 2s
      timeout: 2s
      retries: 15
    restart: unless-stopped
    networks: [v2v]

  harness:
    image: v2v-defence:latest
    build: { context: .., dockerfile: deploy/Dockerfile }
    hostname: harness
    command: ["harness", "${V2V_SCENARIO:-scenarios/paper/neo.yaml}", "--connect", "tcp/router:7447",
              "--mode", "realtime", "--record", "/data/run.jsonl"]
    environment: *service-env
    volumes:
      - ../out/swarm:/data
    depends_on:
      router: { condition: service_healthy }
    restart: "no"                    # one scene, then exit; the record stays in out/swarm/
    networks: [v2v]

  vehicle:                           # docker compose up --scale vehicle=N
    image: v2v-defence:latest
    command: ["vehicle", "--connect", "tcp/router:7447"]
    environment: *service-env        # id: V2V_VEHICLE_ID, else replica N -> N-th of V2V_VEHICLES
    depends_on:
      router: { condition: service_healthy }
    restart: on-failure
    stop_grace_period: 3s
    networks: [v2v]

networks:
  v2v:
    driver: bridge
