# Secure variant (mutual TLS + access control + signed messages), an override of the base file:
#   v2v certs init --out out/certs
#   v2v certs issue router harness A B C --out out/certs --dns router
#   python -c "from deploy.acl import write_acl; write_acl(['A','B','C'], 'out/certs/acl.json5')"
#   docker compose -f deploy/docker-compose.yml -f deploy/docker-compose.secure.yml up --scale vehicle=3
# The router is played by our image here: `v2v router --secure` reads the generated ACL file
# (zenohd would need it inlined in its json5). Namespace runner: v2v swarm ... --secure.
services:
  router:
    image: v2v-defence:latest
    entrypoint: ["v2v"]
    command: ["router", "--secure", "--certs", "/certs", "--acl", "/certs/acl.json5",
              "--listen", "tls/0.0.0.0:7447"]
    volumes:
      - ../out/certs:/certs:ro
    healthcheck:
      test: ["CMD", "python", "-c", "import socket; socket.create_connection(('127.0.0.1', 7447), 2).close()"]

  harness:
    command: ["harness", "${V2V_SCENARIO:-scenarios/paper/neo.yaml}", "--connect", "tls/router:7447",
              "--mode", "realtime", "--record", "/data/run.jsonl", "--secure", "--certs", "/certs"]
    environment:
      V2V_CONNECT: tls/router:7447
    volumes:
      - ../out/certs:/certs:ro

  vehicle:
    command: ["vehicle", "--connect", "tls/router:7447", "--secure", "--certs", "/certs"]
    environment:
      V2V_CONNECT: tls/router:7447
    volumes:
      - ../out/certs:/certs:ro
