# uw-companion as a BlueOS extension. Build from the repository's top folder:
#   docker build -f deploy/blueos/Dockerfile -t uw-companion-blueos .
# BlueOS reads the LABELs below (docs/blueos.md). The image needs a 64-bit (arm64) BlueOS: numba,
# which the planner's and the emulator's kernels use, has no 32-bit ARM wheels.
FROM python:3.11-slim

WORKDIR /src
COPY pyproject.toml setup.py README.md ./
COPY companion companion
COPY sitl sitl
COPY lab lab
COPY missions missions
RUN python -m pip install --no-cache-dir --no-compile . && cd / && rm -rf /src
COPY deploy/blueos/companion.toml /etc/uw-companion/companion.toml

# The extension's folder on the vehicle: its config and its MCAP logs survive updates.
VOLUME /root/.config
WORKDIR /root/.config
ENTRYPOINT ["sh", "-c", "[ -f companion.toml ] || cp /etc/uw-companion/companion.toml .; exec companion run --config companion.toml"]

LABEL version="0.1.0"
# Host networking: BlueOS's MAVLink router endpoint (127.0.0.1:14770) and the ground-station port
# (14560) are the host's. The bind keeps config and logs in the extension's folder on the vehicle.
LABEL permissions='{\
  "NetworkMode": "host",\
  "HostConfig": {\
    "NetworkMode": "host",\
    "Binds": ["/usr/blueos/extensions/uw-companion:/root/.config"]\
  }\
}'
# Who publishes the image and where its sources are: given when building, e.g.
#   --build-arg OWNER=your-github-name --build-arg REPO=uw-companion --build-arg MAINTAINER="..." ...
ARG AUTHOR
ARG AUTHOR_EMAIL
ARG MAINTAINER
ARG MAINTAINER_EMAIL
ARG OWNER
ARG REPO
LABEL authors='[{"name": "$AUTHOR", "email": "$AUTHOR_EMAIL"}]'
LABEL company='{"about": "MAVLink companion computer for ArduSub vehicles: path planning, routing, MCAP logs", "name": "$MAINTAINER", "email": "$MAINTAINER_EMAIL"}'
LABEL type="device-integration"
LABEL tags='["mavlink", "navigation", "path-planning", "logging"]'
LABEL readme='https://raw.githubusercontent.com/$OWNER/$REPO/{tag}/docs/blueos.md'
LABEL links='{"docs": "https://github.com/$OWNER/$REPO/blob/main/docs/blueos.md", "source": "https://github.com/$OWNER/$REPO"}'
LABEL requirements="core >= 1.1"
