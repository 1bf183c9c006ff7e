# The MPO image: the official Ray image at the version pyproject.toml pins (ray==2.61.*,
# Python 3.11) with the project installed, for the KubeRay manifests in deploy/kuberay/ (and
# for `docker.image` in deploy/cluster.yaml, if you would rather not install at `ray up`).
# Build it from the repository root:
#
#   docker build -f deploy/Dockerfile -t mpo:0.2.0 .
#
# For a GPU learner, build FROM rayproject/ray:2.61.0-py311-gpu and pass the CUDA wheel index
# of torch that matches its CUDA version: --build-arg TORCH_INDEX=<that index>.
FROM rayproject/ray:2.61.0-py311-cpu

# The image's user `ray` is uid 1000, group `users` (gid 100): numeric ids below, so that any
# host resolves them.
USER 0
# Offscreen MuJoCo rendering needs libEGL and Mesa's drivers, the packages deploy/setup.sh
# installs; their versions are the base image's Ubuntu release's, hence no pins.
# hadolint ignore=DL3008
RUN apt-get update \
    && DEBIAN_FRONTEND=noninteractive apt-get install -y --no-install-recommends \
        libegl1 libegl-mesa0 libgl1-mesa-dri libgles2 \
    && rm -rf /var/lib/apt/lists/*
USER 1000
ENV MUJOCO_GL=egl

# torch first, the CPU build of the version pyproject.toml pins: the project's own
# requirement would otherwise fetch the multi-GB CUDA build from the default index.
ARG TORCH_INDEX=https://download.pytorch.org/whl/cpu
RUN pip install --no-cache-dir "torch==2.13.0" --index-url "${TORCH_INDEX}"

# The project, into the image's Python (the one Ray runs); the rest of its requirements,
# ray==2.61.* among them, come from pyproject.toml.
WORKDIR /home/ray/mpo
COPY --chown=1000:100 pyproject.toml README.md ./
COPY --chown=1000:100 envs envs
COPY --chown=1000:100 learner learner
COPY --chown=1000:100 scene_workers scene_workers
COPY --chown=1000:100 protos protos
COPY --chown=1000:100 deploy deploy
RUN pip install --no-cache-dir . \
    && python -c "import learner.cli, scene_workers.actor, envs"
