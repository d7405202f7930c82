# The deployment: API + two Celery workers on Redis, PostgreSQL for the metadata, blobs on
# a shared volume. Every service waits for what it needs to be healthy.
#   MICROBAKE_TOKENS=write:change-me docker compose -f docker/compose.yml up --build
name: microbake
x-microbake: &microbake
  build: {context: .., dockerfile: docker/Dockerfile}
  image: microbake:latest
  environment:
    MICROBAKE_BROKER_URL: redis://redis:6379/0
    MICROBAKE_DATABASE_URL: postgresql+psycopg://microbake:microbake@postgres:5432/microbake
    MICROBAKE_TOKENS: ${MICROBAKE_TOKENS:?set MICROBAKE_TOKENS=read:TOKEN,write:TOKEN}
    MICROBAKE_DATA_DIR: /data
  volumes: [blobs:/data]
  depends_on:
    redis: {condition: service_healthy}
    postgres: {condition: service_healthy}

services:
  redis:
    image: redis:7-alpine
    command: ["redis-server", "--appendonly", "yes"]
    healthcheck: {test: ["CMD", "redis-cli", "ping"], interval: 5s, timeout: 3s, retries: 10}
    volumes: [redis:/data]
  postgres:
    image: postgres:16-alpine
    environment: {POSTGRES_USER: microbake, POSTGRES_PASSWORD: microbake, POSTGRES_DB: microbake}
    healthcheck: {test: ["CMD-SHELL", "pg_isready -U microbake"], interval: 5s, timeout: 3s, retries: 10}
    volumes: [postgres:/var/lib/postgresql/data]
  api:
    <<: *microbake
    command: ["microbake", "serve", "--host", "0.0.0.0", "--port", "8000"]
    ports: ["8000:8000"]
    healthcheck: {test: ["CMD", "curl", "-fsS", "http://127.0.0.1:8000/readyz"], interval: 10s, timeout: 3s, retries: 10}
  worker:
    <<: *microbake
    command: ["microbake", "worker", "--concurrency", "1"]
    deploy: {replicas: 2}
    healthcheck: {disable: true}
    depends_on:
      api: {condition: service_healthy}

volumes:
  blobs: {}
  redis: {}
  postgres: {}
