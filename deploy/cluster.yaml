# MPO on AWS with the Ray cluster launcher. From the repository root:
#
#   ray up deploy/cluster.yaml                   # head + the minimum of scene-worker nodes
#   ray dashboard deploy/cluster.yaml &          # the dashboard on 127.0.0.1:8265 (SSH tunnel)
#   ray job submit --address http://127.0.0.1:8265 -- \
#       mpo train --address auto --scenes 16 \
#       --config ~/mpo/deploy/cluster_train.yaml --out ~/runs/usv-mpo-s0 --no-progress
#   ray down deploy/cluster.yaml
#
# The head node hosts the learner actor (custom resource `learner`) and the job's driver; the
# scene workers ask for the custom resource `scenes`, which only the worker node type has, so
# they all land on worker nodes and the autoscaler adds nodes when `mpo scale` asks for more.
# Every node runs in the official Ray image at the version pyproject.toml pins (Python 3.11);
# the setup commands install the project into it. deploy/README.md has the details.
cluster_name: mpo

# `ray up` ships this machine's ~/.ray/auth_token (it makes one if there is none) to every
# node; the dashboard, the jobs API and the metrics endpoints then want it as a Bearer token.
auth_mode: token

# Scene-worker nodes, in addition to the head.
max_workers: 4
upscaling_speed: 1.0
idle_timeout_minutes: 10

provider:
  type: aws
  region: us-west-2
  availability_zone: us-west-2a,us-west-2b
  cache_stopped_nodes: false

auth:
  ssh_user: ubuntu

# Every command below runs inside this container. No ImageId is given, so the launcher picks
# its default AWS Deep Learning AMI for the region, which has Docker (and the NVIDIA runtime).
docker:
  image: rayproject/ray:2.61.0-py311-cpu
  # A GPU learner: uncomment, give the head a GPU instance type (see below) and install the
  # CUDA build of torch==2.13.0 in head_setup_commands instead of the CPU one.
  # head_image: rayproject/ray:2.61.0-py311-gpu
  container_name: mpo
  pull_before_run: true
  run_options:
    - --ulimit nofile=65536:65536

available_node_types:
  head:
    # The learner actor asks for a share of `learner`; only this node type has it.
    resources: {"learner": 1}
    node_config:
      # CPU learner. For a GPU learner pick a GPU instance type (g5.xlarge: 1 x A10G, 4 vCPU;
      # g6.xlarge: 1 x L4) and run `mpo train ... --learner-gpus 1`.
      InstanceType: m5.2xlarge
      BlockDeviceMappings:
        - DeviceName: /dev/sda1
          Ebs:
            VolumeSize: 100
  scenes:
    min_workers: 1
    max_workers: 4
    # `scenes` marks the node type the scene workers go to; set it to the instance type's
    # vCPU count (m5.2xlarge: 8), one scene worker per CPU. CPU itself is auto-detected.
    resources: {"scenes": 8}
    node_config:
      InstanceType: m5.2xlarge
      BlockDeviceMappings:
        - DeviceName: /dev/sda1
          Ebs:
            VolumeSize: 100

head_node_type: head

# The repository (run `ray up` from its root); .gitignore keeps .venv/ and runs/ at home.
file_mounts:
  "~/mpo": "."
rsync_exclude:
  - "**/.git"
  - "**/.git/**"
rsync_filter:
  - ".gitignore"

# The EGL/Mesa libraries deploy/setup.sh installs, for offscreen MuJoCo rendering.
setup_commands:
  - >-
    sudo apt-get update -qq &&
    sudo DEBIAN_FRONTEND=noninteractive apt-get install -y -qq --no-install-recommends
    libegl1 libegl-mesa0 libgl1-mesa-dri libgles2
  - grep -q MUJOCO_GL ~/.bashrc || echo 'export MUJOCO_GL=egl' >> ~/.bashrc

# torch first, the CPU build of the version pyproject.toml pins (a plain `pip install` of
# the project would fetch the CUDA build), then the project into the image's Python.
head_setup_commands:
  - pip install -q "torch==2.13.0" --index-url https://download.pytorch.org/whl/cpu
  - pip install -q -e ~/mpo
worker_setup_commands:
  - pip install -q "torch==2.13.0" --index-url https://download.pytorch.org/whl/cpu
  - pip install -q -e ~/mpo

# The head advertises `learner` and serves the dashboard on every interface (the security
# group the launcher makes lets only the cluster's own nodes and SSH in); every node exports
# Ray's metrics on port 8080 for Prometheus.
head_start_ray_commands:
  - ray stop
  - >-
    ulimit -n 65536;
    ray start --head --port=6379 --object-manager-port=8076
    --autoscaling-config=~/ray_bootstrap_config.yaml
    --dashboard-host=0.0.0.0 --metrics-export-port=8080
    --resources='{"learner": 1}'

# The worker's `scenes` comes from its node type's resources above (the launcher passes them
# to `ray start`).
worker_start_ray_commands:
  - ray stop
  - >-
    ulimit -n 65536;
    ray start --address=$RAY_HEAD_IP:6379 --object-manager-port=8076
    --metrics-export-port=8080
