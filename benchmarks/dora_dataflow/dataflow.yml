# One lockstep tick of `hil run paper-c --mode lockstep`, as a dora-rs dataflow (benchmarks/dora_lockstep.py).
# Node scripts are named *_node.py: a platform.py beside them would shadow the standard library's module.
# platform: state k+2 on measurement k (states 0, 1 at start); plant: tick k on command k and platform k+1
# (measurement k+1 out, then plant/state k); controller: command k and status k on measurement k and platform k;
# recorder: a copy of every message. No timer: the plant's clock is the exchange itself.
nodes:
  - id: platform
    path: platform_node.py
    inputs:
      measurement: plant/measurement
    outputs:
      - state
      - viz

  - id: plant
    path: plant_node.py
    inputs:
      platform_state: platform/state
      command: controller/command
    outputs:
      - measurement
      - state
      - viz

  - id: controller
    path: controller_node.py
    inputs:
      measurement: plant/measurement
      platform_state: platform/state
    outputs:
      - command
      - status

  # Backpressure, like the recorder's BLOCK in ours: it loses nothing (it counts what it got).
  - id: recorder
    path: recorder_node.py
    inputs:
      platform_state: {source: platform/state, queue_size: 1000, queue_policy: backpressure}
      platform_viz: {source: platform/viz, queue_size: 1000, queue_policy: backpressure}
      plant_measurement: {source: plant/measurement, queue_size: 1000, queue_policy: backpressure}
      plant_state: {source: plant/state, queue_size: 1000, queue_policy: backpressure}
      plant_viz: {source: plant/viz, queue_size: 1000, queue_policy: backpressure}
      controller_command: {source: controller/command, queue_size: 1000, queue_policy: backpressure}
      controller_status: {source: controller/status, queue_size: 1000, queue_policy: backpressure}
