# The embedded default in one container: API + supervised worker, SQLite, blobs and a
# filesystem broker under the /data volume.
#   MICROBAKE_TOKENS=write:change-me docker compose -f docker/compose.embedded.yml up --build
name: microbake-embedded
services:
  microbake:
    build: {context: .., dockerfile: docker/Dockerfile}
    environment:
      MICROBAKE_TOKENS: ${MICROBAKE_TOKENS:?set MICROBAKE_TOKENS=read:TOKEN,write:TOKEN}
    ports: ["8000:8000"]
    volumes: [data:/data]
volumes:
  data: {}
