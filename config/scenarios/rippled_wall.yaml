# Case 2 (paper eq. 51): rippled wall until 7 s, flat until 7.62 s, then lost. Layered on config/kiro.yaml.
/**:
  ros__parameters:
    scenario:
      name: rippled_wall
      duration_s: 12.0                      # paper, sec. 4.1
      wall_x_mm: 2200.0                     # paper, eq. 51
      loss_time_s: 7.62                     # paper, eq. 51
      wall_x_after_mm: 2535.0               # paper, eq. 51
      wall_ramp_s: 0.0                      # paper: the wall steps (no ramp)
      ripple_amplitude_mm: 20.0             # paper, eq. 51
      ripple_period_s: 1.75                 # paper, eq. 51
      ripple_end_s: 7.0                     # paper, eq. 51
      friction_ratio: 0.0                   # paper, case 2 has no friction
    task:
      x_initial_mm: [2000.0, 0.0, 150.0]            # paper, sec. 4.2
      x_desired_start_mm: [2300.0, 0.0, 200.0]      # paper, sec. 4.2: x_d = (2300, 0, 200 + 20 t)
      x_desired_velocity_mm_s: [0.0, 0.0, 20.0]     # paper, sec. 4.2
      force_desired_n: [100.0, 0.0, 0.0]            # paper, sec. 4.2 (F_d, moments 0)
      tool_rpy_deg: [0.0, 90.0, 0.0]                # assumed: tool z axis along +x, into the wall; held
