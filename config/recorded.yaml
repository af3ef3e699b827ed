# Layered on config/kiro.yaml when the nodes are started one by one with a kiro_recorder
# (README, "Quick starts"; docs/usage.md): every node waits for the recorder before the first step, so the bag has
# every message from period 0 on; the recorder logs in sim time like the nodes.
/**:
  ros__parameters:
    use_sim_time: true
    graph:
      extra_subscribers: 1                  # the kiro_recorder
