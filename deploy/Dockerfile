# The V2V service image: the harness and every vehicle run from it (ENTRYPOINT v2v).
#   docker build -f deploy/Dockerfile -t v2v-defence:latest .
FROM python:3.11-slim

# libusb-1.0-0: open3d's wheel links against it (import fails without it);
# iproute2, iptables: network-fault tooling inside a container (same as the namespace runner)
RUN apt-get update \
 && apt-get install -y --no-install-recommends libusb-1.0-0 libgomp1 iproute2 iptables \
 && rm -rf /var/lib/apt/lists/*

ENV PYTHONDONTWRITEBYTECODE=1 PYTHONUNBUFFERED=1 PIP_NO_CACHE_DIR=1
WORKDIR /app
# dependencies first (cached layer), then the source
COPY pyproject.toml README.md ./
COPY proto ./proto
COPY services ./services
COPY sim_harness ./sim_harness
COPY deploy ./deploy
COPY scenarios ./scenarios
RUN pip install --upgrade pip && pip install .

RUN useradd --create-home --uid 10001 v2v && mkdir -p /data && chown v2v /data
USER v2v

# the health check of a vehicle/harness container: its router answers on TCP
HEALTHCHECK --interval=5s --timeout=3s --start-period=20s --retries=3 \
  CMD python -c "import os,socket; e=os.environ.get('V2V_CONNECT','tcp/router:7447').split('/',1)[1]; h,p=e.rsplit(':',1); socket.create_connection((h,int(p)),2).close()"

ENTRYPOINT ["v2v"]
CMD ["--help"]
