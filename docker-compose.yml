# The multi-host layout of CloudNav: the same commands `cloudnav up` runs as local processes, one service
# each. Agents reach the cloud's Zenoh router at tls/api:7447 with mutual TLS: the one-shot `enrol` service
# issues each agent's certificate from the fleet CA (kept in the cloud's data volume, /data/pki) into the
# `identities` volume, which the agents mount read-only and nothing else of the cloud's (see SECURITY.md).
# On real vehicles, copy each identity folder to its vehicle instead. Each simulator sends MAVLink to its agent.
x-cloudnav: &cloudnav
  build: .
  image: cloudnav:latest
  environment: &env
    CLOUDNAV_DATA_DIR: /data
    CLOUDNAV_DATABASE_URL: postgresql+psycopg://cloudnav:cloudnav@postgres:5432/cloudnav
    CLOUDNAV_REDIS_URL: redis://redis:6379/0
    CLOUDNAV_ZENOH_LISTEN: tls/0.0.0.0:7447
    CLOUDNAV_API_HOST: 0.0.0.0
    CLOUDNAV_API_PORT: "8000"
    OPENBLAS_NUM_THREADS: "1"
  volumes:
    - cloudnav-data:/data

services:
  redis:
    image: redis:7
    command: ["redis-server", "--save", "", "--appendonly", "no"]
    healthcheck:
      test: ["CMD", "redis-cli", "ping"]
      interval: 5s
      timeout: 3s
      retries: 10

  postgres:
    image: postgres:15
    environment:
      POSTGRES_USER: cloudnav
      POSTGRES_PASSWORD: cloudnav
      POSTGRES_DB: cloudnav
    healthcheck:
      test: ["CMD", "pg_isready", "-U", "cloudnav"]
      interval: 5s
      timeout: 3s
      retries: 10

  enrol:  # once: the fleet CA (first run) and the agents' identities; skipped for those already enrolled
    <<: *cloudnav
    command:
      - sh
      - -c
      - |
        set -e
        for a in uav:uav-1 uav:uav-2 robot:robot-1; do
          kind=$${a%%:*}; id=$${a#*:}
          [ -f /identities/$$id/key.pem ] || cloudnav agent enroll --data-dir /data --id $$id --kind $$kind --out /identities/$$id
        done
    volumes:
      - cloudnav-data:/data
      - identities:/identities

  api:
    <<: *cloudnav
    hostname: api  # the router's certificate is issued for this name (agents dial tls/api:7447)
    command: ["cloudnav", "api"]
    environment:
      <<: *env
      # set a token of your own before exposing the API
      CLOUDNAV_BOOTSTRAP_TOKEN: ${CLOUDNAV_BOOTSTRAP_TOKEN:-cn_change-me-compose-operator-token}
    ports: ["8000:8000", "7447:7447"]
    depends_on:
      redis: {condition: service_healthy}
      postgres: {condition: service_healthy}
      enrol: {condition: service_completed_successfully}  # the router opens with every agent's rules
    healthcheck:
      test: ["CMD", "python", "-c", "import httpx,sys; sys.exit(httpx.get('http://127.0.0.1:8000/health', timeout=5).status_code != 200)"]
      interval: 10s
      timeout: 8s
      retries: 12

  worker:
    <<: *cloudnav
    command: ["celery", "-A", "workers.celery_app", "worker", "-l", "INFO", "-Q", "cloudnav", "-c", "2",
              "--without-gossip", "--without-mingle"]
    depends_on:
      redis: {condition: service_healthy}
      postgres: {condition: service_healthy}
    healthcheck:
      test: ["CMD", "celery", "-A", "workers.celery_app", "inspect", "ping", "-t", "5"]
      interval: 15s
      timeout: 10s
      retries: 8

  sim-uav-1:
    <<: *cloudnav
    command: ["cloudnav", "sim", "uav", "--id", "uav-1", "--system-id", "1", "--target-host", "agent-uav-1", "--port", "14540"]
    healthcheck:
      test: ["CMD-SHELL", "kill -0 1"]  # PID 1 is the cloudnav process
      interval: 10s
      timeout: 3s
      retries: 3

  agent-uav-1:
    <<: *cloudnav
    command: ["cloudnav", "agent", "uav", "--id", "uav-1", "--mavlink", "udpin:0.0.0.0:14540", "--cloud", "tls/api:7447",
              "--identity", "/identities/uav-1"]
    volumes:
      - identities:/identities:ro
    depends_on:
      api: {condition: service_healthy}
      sim-uav-1: {condition: service_started}
    healthcheck:
      test: ["CMD-SHELL", "kill -0 1"]  # PID 1 is the cloudnav process
      interval: 10s
      timeout: 3s
      retries: 3

  sim-uav-2:
    <<: *cloudnav
    command: ["cloudnav", "sim", "uav", "--id", "uav-2", "--system-id", "2", "--target-host", "agent-uav-2", "--port", "14540",
              "--home", "60.16915,24.94160,15"]
    healthcheck:
      test: ["CMD-SHELL", "kill -0 1"]  # PID 1 is the cloudnav process
      interval: 10s
      timeout: 3s
      retries: 3

  agent-uav-2:
    <<: *cloudnav
    command: ["cloudnav", "agent", "uav", "--id", "uav-2", "--mavlink", "udpin:0.0.0.0:14540", "--cloud", "tls/api:7447",
              "--identity", "/identities/uav-2"]
    volumes:
      - identities:/identities:ro
    depends_on:
      api: {condition: service_healthy}
      sim-uav-2: {condition: service_started}
    healthcheck:
      test: ["CMD-SHELL", "kill -0 1"]  # PID 1 is the cloudnav process
      interval: 10s
      timeout: 3s
      retries: 3

  agent-robot-1:
    <<: *cloudnav
    command: ["cloudnav", "agent", "robot", "--id", "robot-1", "--sim", "--anchor=60.16920,24.94030",
              "--patrol=0,0;8,0;8,6;0,6", "--cloud", "tls/api:7447", "--identity", "/identities/robot-1"]
    volumes:
      - identities:/identities:ro
    depends_on:
      api: {condition: service_healthy}
    healthcheck:
      test: ["CMD-SHELL", "kill -0 1"]  # PID 1 is the cloudnav process
      interval: 10s
      timeout: 3s
      retries: 3

volumes:
  cloudnav-data:
  identities:
