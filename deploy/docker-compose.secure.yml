# Secure variant (mutual TLS on both buses + access control + signed messages), an override
# of the base file:
#   python -m deploy.secure_setup --certs out/certs --vehicles A,B,C
#   V2V_VEHICLES=A,B,C docker compose -f deploy/docker-compose.yml \
#     -f deploy/docker-compose.secure.yml up --scale vehicle=3
# Both routers run zenohd with the generated CERTS/router-secure.json5 (TLS + inlined ACL);
# the namespace runner plays them as `v2v router --secure --certs --acl` with that file:
#   v2v swarm deploy/docker-compose.yml --secure [--faults partition-3s]
# V2V_CERTS moves the certificate folder (default out/certs, beside deploy/).
services:
  router:
    command: ["-c", "/certs/router-secure.json5"]
    volumes:
      - ${V2V_CERTS:-../out/certs}:/certs:ro

  sensor-router:
    command: ["-c", "/certs/router-secure.json5"]
    volumes:
      - ${V2V_CERTS:-../out/certs}:/certs:ro

  router-b:                          # bridged to router over TLS (its client certificate: CN router)
    command: ["-c", "/certs/router-secure.json5", "-e", "tls/router:7447"]
    volumes:
      - ${V2V_CERTS:-../out/certs}:/certs:ro

  harness:
    command: ["harness", "${V2V_SCENARIO:-scenarios/paper/neo.yaml}", "--connect", "tls/sensor-router:7447",
              "--mode", "realtime", "--record", "/data/run.jsonl", "--secure", "--certs", "/certs"]
    environment:
      V2V_CONNECT: tls/sensor-router:7447
    volumes:
      - ${V2V_CERTS:-../out/certs}:/certs:ro

  vehicle:
    command: ["vehicle", "--secure", "--certs", "/certs"]
    environment:
      V2V_CONNECT: tls/router:7447
      V2V_SIM_CONNECT: tls/sensor-router:7447
    volumes:
      - ${V2V_CERTS:-../out/certs}:/certs:ro
