# MPO on your own machines with the Ray cluster launcher (`local` provider). Each machine
# needs Python 3.11, SSH access for `auth.ssh_user` with the key below, and the ports of a Ray
# cluster plus the learner's gRPC port (50051, deploy/cluster_train.yaml) open between them.
# From the repository root, after putting your addresses in `provider`:
#
#   ray up deploy/cluster-onprem.yaml
#   ray dashboard deploy/cluster-onprem.yaml &
#   ray job submit --address http://127.0.0.1:8265 -- \
#       ~/mpo/.venv/bin/mpo train --address auto --scenes 16 \
#       --config ~/mpo/deploy/cluster_train.yaml --out ~/runs/usv-mpo-s0 --no-progress
#   ray down deploy/cluster-onprem.yaml
#
# Every machine is installed the way the README installs a laptop (bash deploy/setup.sh, a
# .venv in ~/mpo) and runs Ray from that .venv. The head advertises `learner`, each worker
# `scenes` (its CPU count), so the learner runs on the head and the scene workers on the
# workers. The local provider has a single node type, so the resources are set in the start
# commands rather than in `available_node_types`.
cluster_name: mpo-onprem

auth_mode: token

provider:
  type: local
  head_ip: 192.0.2.10
  # The workers: the cluster starts on all of them (min = max = their number).
  worker_ips:
    - 192.0.2.11
    - 192.0.2.12

auth:
  ssh_user: mpo
  ssh_private_key: ~/.ssh/id_ed25519

upscaling_speed: 1.0
idle_timeout_minutes: 5

file_mounts:
  "~/mpo": "."
rsync_exclude:
  - "**/.git"
  - "**/.git/**"
rsync_filter:
  - ".gitignore"

# deploy/setup.sh installs the EGL/Mesa libraries when it runs as root (otherwise it says
# which packages to install), makes ~/mpo/.venv and installs the project with torch pinned.
setup_commands:
  - cd ~/mpo && bash deploy/setup.sh
  - grep -q MUJOCO_GL ~/.bashrc || echo 'export MUJOCO_GL=egl' >> ~/.bashrc

head_start_ray_commands:
  - ~/mpo/.venv/bin/ray stop
  - >-
    ulimit -n 65536;
    ~/mpo/.venv/bin/ray start --head --port=6379
    --autoscaling-config=~/ray_bootstrap_config.yaml
    --dashboard-host=0.0.0.0 --metrics-export-port=8080
    --resources='{"learner": 1}'
worker_start_ray_commands:
  - ~/mpo/.venv/bin/ray stop
  - >-
    ~/mpo/.venv/bin/ray start --address=$RAY_HEAD_IP:6379 --metrics-export-port=8080
    --resources="{\"scenes\": $(nproc)}"
