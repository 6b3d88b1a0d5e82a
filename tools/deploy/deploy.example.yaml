# fpr-deploy configuration: one entry per Raspberry Pi (agent).
# Bring-up of a real robot, in order: docs/bringup.md. Each quadrotor's PX4 parameters
# for these agent configs: fpr-deploy px4-params --agents <their files> --out px4-params/
robot: fpr1
remote_dir: ~/fpr                 # releases/<id>/{venv,agent.yaml}, current -> releases/<id>
python: python3                   # >= 3.11 on the Pi
venv_args: [--system-site-packages]   # reuse Raspberry Pi OS numpy/opencv if installed
pip_args: []
keep_releases: 3
ssh:
  user: pi
  client_keys: [~/.ssh/id_ed25519]
  known_hosts: ~/.ssh/known_hosts
service:
  manager: systemctl-user         # systemctl-user | systemctl (sudo -n) | command (templates below)
  # commands: {restart: "...{unit}...", is_active: "...", enable: "..."}
liveliness:
  kind: zenoh                     # zenoh | command | none
  endpoint: tcp/{host}:7447       # the field bus: tls/{host}:7451 (checked with credentials.pki's gcs certificate)
  timeout_s: 20
# The field bus (docs/security.md): each Pi gets the robot's CA, its own certificate
# and key (uav<index+1>, made by `fpr-certs init --out pki/`) in credentials.dir
# (ca.pem, node.pem, node.key 0600, folder 0700; never the CA key), and with
# mavlink_keys its MAVLink signing key (`fpr-certs mavlink-key --pki pki/`) as mavlink.key,
# and the robot's command key (pki/command.key, made by `fpr-certs init`) as command.key:
# each agent config then says `command_key: /etc/fpr/tls/command.key` (without it the
# agent refuses every command; the ground station's command_key names pki/command.key).
# credentials:
#   pki: ../../pki                # relative to this file; keep it (and ca.key) off the robot
#   dir: /etc/fpr/tls             # owned by the ssh user (create it once with sudo)
#   mavlink_keys: true
#   command_key: true             # the default
hosts:                            # index: the 0-based agent (leg) index, as on the bus
  # agent_config: relative to this file (config/agents/uav1.yaml is agent 0, thesis quadrotor 1)
  - {name: pi1, host: 192.168.1.11, index: 0, agent_config: ../../config/agents/uav1.yaml}
  - {name: pi2, host: 192.168.1.12, index: 1, agent_config: ../../config/agents/uav2.yaml}
  - {name: pi3, host: 192.168.1.13, index: 2, agent_config: ../../config/agents/uav3.yaml}
