# The same setup as a developer machine, in an image: Debian 12 with Python 3.11, then
# scripts/setup.sh (Debian packages, .venv with the pinned wheels, colcon build).
# Untested here: no Docker engine runs on the machines this project is developed on.
#   docker build -f docker/Dockerfile -t excavator-autonomy .
#   docker run --rm excavator-autonomy scripts/test.sh
FROM python:3.11-slim-bookworm
RUN apt-get update -qq && apt-get install -y -qq --no-install-recommends \
      build-essential cmake git procps && rm -rf /var/lib/apt/lists/*
WORKDIR /work
COPY . /work
ENV PYTHON=python3.11 MUJOCO_GL=egl
RUN bash scripts/setup.sh
CMD ["bash", "scripts/run_demo.sh"]
